"""`slam run --calibration FILE`: the rig's calibration from a file, for bags without camera_info (or a wrong one).

Two formats, told apart by content. A ROS camera_info YAML gives IR1, in either spelling: the file
`camera_calibration` and `camera_info_manager` write (image_width, camera_matrix: {data: [...]}, distortion_model,
distortion_coefficients) or a sensor_msgs/CameraInfo message as `rostopic echo` or `ros2 topic echo` prints it
(width, height, K or k, D or d). A Kalibr camchain (`kalibr_calibrate_cameras`' camchain.yaml: cam0, cam1, ...)
gives IR1 as cam0 and, where it has one, the colour camera and the IR1→colour extrinsic.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datasets.camera import Camera
from datasets.errors import InputError
from datasets.realsense_msgs import ros_distortion_model

# Kalibr distortion models → ROS camera_info names, with the number of coefficients each takes.
_KALIBR_DISTORTION = {"radtan": ("plumb_bob", 4), "equidistant": ("equidistant", 4), "none": ("none", 0)}


@dataclass(frozen=True)
class Calibration:
    """What a calibration file gives: IR1 always; the colour camera and T_ir1_color (colour → IR1) together or not."""

    ir1: Camera
    color: Camera | None = None
    T_ir1_color: np.ndarray | None = None


def read_calibration(path: Path) -> Calibration:
    """The calibration in a camera_info YAML or a Kalibr camchain; InputError naming the file for anything bad."""
    from ruamel.yaml import YAML, YAMLError

    try:
        doc = YAML(typ="safe").load(Path(path).read_text())
    except OSError as err:
        raise InputError(f"--calibration {path}: {err.strerror or err}") from None
    except (YAMLError, UnicodeDecodeError) as err:
        raise InputError(f"--calibration {path}: not YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise InputError(f"--calibration {path}: expected a camera_info or Kalibr camchain mapping")
    is_camchain = any(re.fullmatch(r"cam\d+", str(key)) for key in doc)
    return _camchain(path, doc) if is_camchain else Calibration(_camera_info(path, doc))


def _matrix(value) -> list[float]:
    data = value.get("data") if isinstance(value, dict) else value
    return [float(x) for x in data]


def _first(doc: dict, *keys):
    return next((doc[k] for k in keys if k in doc), None)


def _camera_info(path: Path, doc: dict) -> Camera:
    width, height = _first(doc, "image_width", "width"), _first(doc, "image_height", "height")
    K, D = _first(doc, "camera_matrix", "K", "k"), _first(doc, "distortion_coefficients", "D", "d")
    try:
        K = _matrix(K)
        D = tuple(_matrix(D)) if D is not None else ()
        width, height = int(width), int(height)
    except (TypeError, ValueError, AttributeError):
        raise InputError(f"--calibration {path}: needs image_width/width, image_height/height and camera_matrix/K "
                         f"as numbers") from None
    if len(K) != 9 or not (K[0] > 0 and K[4] > 0) or width <= 0 or height <= 0:
        raise InputError(f"--calibration {path}: uncalibrated (fx={K[0] if K else None}, "
                         f"fy={K[4] if len(K) > 4 else None}, {width}x{height})")
    return _camera(width, height, K[0], K[4], K[2], K[5], str(doc.get("distortion_model", "plumb_bob")), D)


def _camera(width, height, fx, fy, cx, cy, model: str, D: tuple[float, ...]) -> Camera:
    model = ros_distortion_model(model)
    if not any(D):
        model, D = "none", ()
    return Camera(width, height, fx, fy, cx, cy, model, D)


def _camchain(path: Path, doc: dict) -> Calibration:
    """cam0 is IR1; the colour camera is the one whose rostopic names colour, else cam1 unless it names an IR stream."""
    if "cam0" not in doc:
        raise InputError(f"--calibration {path}: a Kalibr camchain without cam0 (IR1)")
    names = sorted((k for k in doc if re.fullmatch(r"cam\d+", str(k))), key=lambda k: int(k[3:]))
    topics = {name: str(doc[name].get("rostopic", "")) if isinstance(doc[name], dict) else "" for name in names}
    color = next((n for n in names[1:] if "color" in topics[n]), None)
    if color is None and len(names) > 1 and "infra" not in topics[names[1]]:
        color = names[1]
    ir1 = _kalibr_camera(path, doc, "cam0")
    if color is None:
        return Calibration(ir1)
    T_cn_c0 = np.eye(4)
    for n in range(1, int(color[3:]) + 1):
        if f"cam{n}" not in doc:
            raise InputError(f"--calibration {path}: no cam{n}, which chains cam0 to the colour camera {color}")
        T_cn_c0 = _transform(path, _mapping(path, doc, f"cam{n}"), f"cam{n}") @ T_cn_c0
    return Calibration(ir1, _kalibr_camera(path, doc, color), np.linalg.inv(T_cn_c0))


def _mapping(path: Path, doc: dict, name: str) -> dict:
    if not isinstance(doc[name], dict):
        raise InputError(f"--calibration {path}: {name} is not a mapping")
    return doc[name]


def _kalibr_camera(path: Path, doc: dict, name: str) -> Camera:
    cam = _mapping(path, doc, name)
    model = cam.get("camera_model")
    if model != "pinhole":
        raise InputError(f"--calibration {path}: {name}.camera_model {model!r} is not supported (pinhole only)")
    intrinsics = _numbers(path, cam, name, "intrinsics", 4, "[fu, fv, pu, pv]")
    resolution = _numbers(path, cam, name, "resolution", 2, "[width, height]")
    if not (intrinsics[0] > 0 and intrinsics[1] > 0 and min(resolution) > 0
            and all(r == round(r) for r in resolution)):
        raise InputError(f"--calibration {path}: {name} is uncalibrated (intrinsics {intrinsics}, "
                         f"resolution {resolution})")
    distortion = cam.get("distortion_model", "none")
    if distortion not in _KALIBR_DISTORTION:
        raise InputError(f"--calibration {path}: {name}.distortion_model {distortion!r} is not supported "
                         f"(expected {', '.join(_KALIBR_DISTORTION)})")
    ros_model, n_coeffs = _KALIBR_DISTORTION[distortion]
    D = _numbers(path, cam, name, "distortion_coeffs", n_coeffs, f"for {distortion}") if n_coeffs else []
    return _camera(int(resolution[0]), int(resolution[1]), *intrinsics, ros_model, tuple(D))


def _numbers(path: Path, cam: dict, name: str, key: str, n: int, what: str) -> list[float]:
    try:
        values = [float(x) for x in cam[key]]
    except (KeyError, TypeError, ValueError):
        values = None
    if values is None or len(values) != n or not np.all(np.isfinite(values)):
        raise InputError(f"--calibration {path}: {name}.{key} must be {n} numbers {what}, got {cam.get(key)!r}")
    return values


def _transform(path: Path, cam: dict, name: str) -> np.ndarray:
    """T_cn_cnm1: points in the previous camera's frame → this camera's."""
    try:
        T = np.asarray(cam["T_cn_cnm1"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        T = None
    if T is None or T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], (0, 0, 0, 1)) \
            or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4):
        raise InputError(f"--calibration {path}: {name}.T_cn_cnm1 must be a 4x4 rigid transform, "
                         f"got {cam.get('T_cn_cnm1')!r}")
    return T
