"""IR1's intrinsics from a ROS camera_info YAML, for bags that carry no camera_info (or a wrong one).

Two spellings are read: the file `camera_calibration` and `camera_info_manager` write (image_width, camera_matrix:
{data: [...]}, distortion_model, distortion_coefficients) and a sensor_msgs/CameraInfo message as `rostopic echo` or
`ros2 topic echo` prints it (width, height, K or k, D or d).
"""
from __future__ import annotations

from pathlib import Path

from datasets.camera import Camera
from datasets.errors import InputError
from datasets.realsense_msgs import ros_distortion_model


def _matrix(value) -> list[float]:
    data = value.get("data") if isinstance(value, dict) else value
    return [float(x) for x in data]


def _first(doc: dict, *keys):
    return next((doc[k] for k in keys if k in doc), None)


def read_camera_info_yaml(path: Path) -> Camera:
    """The Camera a camera_info YAML describes; InputError naming the file for anything unreadable or uncalibrated."""
    from ruamel.yaml import YAML, YAMLError

    try:
        doc = YAML(typ="safe").load(Path(path).read_text())
    except OSError as err:
        raise InputError(f"--calibration {path}: {err.strerror or err}") from None
    except (YAMLError, UnicodeDecodeError) as err:
        raise InputError(f"--calibration {path}: not YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise InputError(f"--calibration {path}: expected a camera_info mapping")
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
    model = ros_distortion_model(str(doc.get("distortion_model", "plumb_bob")))
    if not any(D):
        model, D = "none", ()
    return Camera(width, height, K[0], K[4], K[2], K[5], model, D)
