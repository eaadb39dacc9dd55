"""`--calibration FILE`: IR1's intrinsics from a camera_info YAML, or IR1, colour and their extrinsic from a Kalibr
camchain, for bags without camera_info or with a wrong one."""
from pathlib import Path

import numpy as np
import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.calibration import Calibration, read_calibration
from datasets.camera import Camera
from datasets.errors import InputError
from datasets.layouts import LIBREALSENSE, REALSENSE_ROS

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "test-office_sq1_ell" / "seq.bag"
IR = "/camera/infra1/image_rect_raw"

CAMERA_CALIBRATION_YAML = """\
image_width: 640
image_height: 480
camera_name: infra1
camera_matrix:
  rows: 3
  cols: 3
  data: [390.5, 0.0, 320.25, 0.0, 391.0, 241.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.01, -0.02, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
"""

TOPIC_ECHO_YAML = """\
header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: camera_infra1_optical_frame
height: 48
width: 64
distortion_model: plumb_bob
d: [0.0, 0.0, 0.0, 0.0, 0.0]
k: [38.0, 0.0, 31.5, 0.0, 38.5, 23.5, 0.0, 0.0, 1.0]
"""


def _yaml(tmp_path, text, name="ir1.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_both_camera_info_spellings_are_read(tmp_path):
    assert read_calibration(_yaml(tmp_path, CAMERA_CALIBRATION_YAML)).ir1 == Camera(
        640, 480, 390.5, 391.0, 320.25, 241.5, "plumb_bob", (0.01, -0.02, 0.0, 0.0, 0.0))
    assert read_calibration(_yaml(tmp_path, TOPIC_ECHO_YAML)).ir1 == Camera(64, 48, 38.0, 38.5, 31.5, 23.5)


@pytest.mark.parametrize("text, message", [
    ("image_width: [unclosed", "not YAML"),
    ("- 1\n- 2\n", "expected a camera_info or Kalibr camchain mapping"),
    ("image_width: 640\nimage_height: 480\n", "needs image_width/width"),
    (CAMERA_CALIBRATION_YAML.replace("390.5", "0.0"), "uncalibrated"),
])
def test_a_bad_calibration_file_is_a_one_line_error_naming_it(tmp_path, text, message):
    path = _yaml(tmp_path, text)
    with pytest.raises(InputError) as info:
        read_calibration(path)
    assert message in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.fixture
def bag_without_camera_info(tmp_path, bag_msgs, bag_write_raw) -> Path:
    m = bag_msgs("ros1")
    rng = np.random.default_rng(0)
    messages = [(IR, "sensor_msgs/msg/Image", 1_000_000_000 + i * 33_333_333,
                 m.image(rng.integers(0, 256, (48, 64), dtype=np.uint8), 2_000_000_000 + i * 33_333_333, "mono8"))
                for i in range(4)]
    return bag_write_raw(tmp_path / "no-info.bag", messages)


def test_a_bag_without_camera_info_runs_with_the_given_calibration(tmp_path, bag_without_camera_info, capsys):
    with pytest.raises(InputError, match="give IR1's with `slam run --calibration FILE`"):
        open_recording(bag_without_camera_info)
    camera = read_calibration(_yaml(tmp_path, TOPIC_ECHO_YAML)).ir1
    with open_recording(bag_without_camera_info, calibration=Calibration(camera)) as rec:
        assert rec.rig.ir1 == camera and rec.ir1_calibration == "given"
        assert len(list(rec.frames())) == 4
    out = tmp_path / "out"
    assert slam.cli.main(["run", str(bag_without_camera_info), "--frontend", "raw-ir", "--calibration",
                          str(tmp_path / "ir1.yaml"), "--out", str(out)]) == 0
    assert (out / "report.json").is_file() and "note:" not in capsys.readouterr().out


@pytest.mark.slow
def test_a_given_calibration_replaces_the_bags_with_a_printed_note(tmp_path, capsys):
    camera = read_calibration(_yaml(tmp_path, CAMERA_CALIBRATION_YAML)).ir1
    with open_recording(SAMPLE) as rec:
        assert rec.rig.ir1 != camera and rec.ir1_calibration == "bag"
    with open_recording(SAMPLE, calibration=Calibration(camera)) as rec:
        assert rec.rig.ir1 == camera and rec.ir1_calibration == "given, replacing the bag's"
    out = tmp_path / "out"
    assert slam.cli.main(["run", str(SAMPLE), "--frontend", "raw-ir", "--max-frames", "2", "--calibration",
                          str(tmp_path / "ir1.yaml"), "--out", str(out)]) == 0
    assert f"slam run: note: IR1 intrinsics from {tmp_path / 'ir1.yaml'}, not the bag's camera_info" in \
        capsys.readouterr().out


def test_a_calibration_of_another_size_is_a_one_line_error(tmp_path, capsys):
    path = _yaml(tmp_path, TOPIC_ECHO_YAML)  # 64×48, the sample is 640×480
    assert slam.cli.main(["run", str(SAMPLE), "--calibration", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is 640x480 but its given calibration says 64x48" in err[0]


# A Kalibr camchain as kalibr_calibrate_cameras writes it; cam1 (colour) is turned 90° about z and 5 cm to the side.
CAMCHAIN_YAML = """\
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [0.001, -0.002, 0.0003, 0.0004]
  distortion_model: radtan
  intrinsics: [38.7, 38.9, 32.3, 23.7]
  resolution: [64, 48]
  rostopic: /camera/infra1/image_rect_raw
cam1:
  T_cn_cnm1:
  - [0.0, -1.0, 0.0, -0.05]
  - [1.0, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  distortion_model: radtan
  intrinsics: [40.0, 40.0, 32.0, 24.0]
  resolution: [64, 48]
  rostopic: /camera/color/image_raw
"""


def test_a_kalibr_camchain_gives_ir1_colour_and_their_extrinsic(tmp_path):
    calibration = read_calibration(_yaml(tmp_path, CAMCHAIN_YAML, "camchain.yaml"))
    assert calibration.ir1 == Camera(64, 48, 38.7, 38.9, 32.3, 23.7, "plumb_bob", (0.001, -0.002, 0.0003, 0.0004))
    assert calibration.color == Camera(64, 48, 40.0, 40.0, 32.0, 24.0)
    # a point 1 m in front of IR1, moved into the colour camera as warp_color_to_ir1 does: R p + t of T_cn_cnm1
    p_ir1 = np.array([0.1, 0.0, 1.0, 1.0])
    p_color = np.linalg.inv(calibration.T_ir1_color) @ p_ir1
    assert np.allclose(p_color[:3], (-0.05, 0.1, 1.0))
    assert np.allclose(calibration.color.project(p_color[None, :3]), [[30.0, 28.0]])


def test_the_colour_camera_is_found_by_its_topic_and_chained_through_the_cameras_before_it(tmp_path):
    cam0, color = CAMCHAIN_YAML.split("cam1:")
    ir2 = color.replace("color/image_raw", "infra2/image_rect_raw")
    calibration = read_calibration(_yaml(tmp_path, f"{cam0}cam1:{ir2}cam2:{color}", "camchain.yaml"))
    T_c1_c0 = np.array([[0.0, -1.0, 0.0, -0.05], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    assert np.allclose(calibration.T_ir1_color, np.linalg.inv(T_c1_c0 @ T_c1_c0))
    ir1_and_ir2 = CAMCHAIN_YAML.replace("color/image_raw", "infra2/image_rect_raw")
    assert read_calibration(_yaml(tmp_path, ir1_and_ir2, "stereo.yaml")).color is None


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("cam0:", "camA:").replace("cam1:", "cam2:"), "camchain without cam0"),
    (lambda t: t.replace("[38.7, 38.9, 32.3, 23.7]", "[38.7, 38.9, 32.3]"), "cam0.intrinsics must be 4 numbers"),
    (lambda t: t.replace("camera_model: pinhole", "camera_model: omni", 1), "cam0.camera_model 'omni'"),
    (lambda t: t.replace("distortion_model: radtan", "distortion_model: fov", 1), "cam0.distortion_model 'fov'"),
    (lambda t: t.replace("  - [0.0, 0.0, 0.0, 1.0]\n", ""), "cam1.T_cn_cnm1 must be a 4x4 rigid transform"),
    (lambda t: t.replace("  resolution: [64, 48]\n", "", 1), "cam0.resolution must be 2 numbers"),
    (lambda t: t.split("cam1:")[0] + "cam1: 3\n", "cam1 is not a mapping"),
])
def test_a_bad_camchain_is_a_one_line_error_naming_the_file_and_key(tmp_path, edit, message):
    path = _yaml(tmp_path, edit(CAMCHAIN_YAML), "camchain.yaml")
    with pytest.raises(InputError) as info:
        read_calibration(path)
    assert message in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("layout", [REALSENSE_ROS, LIBREALSENSE])
def test_a_camchain_replaces_the_bags_colour_camera_and_extrinsic(tmp_path, bag_rig, bag_make_frames, layout,
                                                                  capsys, caplog):
    bag = tmp_path / "rig.bag"
    with BagWriter(bag, bag_rig, layout=layout) as writer:
        for frame in bag_make_frames(bag_rig, 4):
            writer.write(frame)
    calibration = read_calibration(_yaml(tmp_path, CAMCHAIN_YAML, "camchain.yaml"))
    with open_recording(bag) as rec:
        assert rec.rig.color == bag_rig.color and rec.color_calibration == "bag"
    with open_recording(bag, calibration=calibration) as rec:
        assert rec.rig.ir1 == calibration.ir1 and rec.rig.color == calibration.color
        assert np.array_equal(rec.rig.T_ir1_color, calibration.T_ir1_color)
        assert rec.color_calibration == "given, replacing the bag's" and len(list(rec.frames())) == 4
    assert "identity assumed" not in caplog.text
    out = tmp_path / "out"
    assert slam.cli.main(["run", str(bag), "--frontend", "raw-ir", "--mode", "mono", "--calibration",
                          str(tmp_path / "camchain.yaml"), "--out", str(out)]) == 0
    assert (f"slam run: note: colour intrinsics and IR1-colour extrinsic from {tmp_path / 'camchain.yaml'}, not "
            f"the bag's camera_info and extrinsics") in capsys.readouterr().out
    wrong_size = _yaml(tmp_path, CAMCHAIN_YAML.replace("resolution: [64, 48]\n  rostopic: /camera/color",
                                                       "resolution: [640, 480]\n  rostopic: /camera/color"))
    with pytest.raises(InputError, match="colour topic .* is 64x48 but its given calibration says 640x480"):
        open_recording(bag, calibration=read_calibration(wrong_size))
