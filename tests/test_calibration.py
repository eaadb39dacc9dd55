"""`--calibration FILE`: IR1's intrinsics from a camera_info YAML, for bags without camera_info or with a wrong one."""
from pathlib import Path

import numpy as np
import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.calibration import read_camera_info_yaml
from datasets.camera import Camera
from datasets.errors import InputError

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
    assert read_camera_info_yaml(_yaml(tmp_path, CAMERA_CALIBRATION_YAML)) == Camera(
        640, 480, 390.5, 391.0, 320.25, 241.5, "plumb_bob", (0.01, -0.02, 0.0, 0.0, 0.0))
    assert read_camera_info_yaml(_yaml(tmp_path, TOPIC_ECHO_YAML)) == Camera(64, 48, 38.0, 38.5, 31.5, 23.5)


@pytest.mark.parametrize("text, message", [
    ("image_width: [unclosed", "not YAML"),
    ("- 1\n- 2\n", "expected a camera_info mapping"),
    ("image_width: 640\nimage_height: 480\n", "needs image_width/width"),
    (CAMERA_CALIBRATION_YAML.replace("390.5", "0.0"), "uncalibrated"),
])
def test_a_bad_calibration_file_is_a_one_line_error_naming_it(tmp_path, text, message):
    path = _yaml(tmp_path, text)
    with pytest.raises(InputError) as info:
        read_camera_info_yaml(path)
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
    camera = read_camera_info_yaml(_yaml(tmp_path, TOPIC_ECHO_YAML))
    with open_recording(bag_without_camera_info, ir1_camera=camera) as rec:
        assert rec.rig.ir1 == camera and rec.ir1_calibration == "given"
        assert len(list(rec.frames())) == 4
    out = tmp_path / "out"
    assert slam.cli.main(["run", str(bag_without_camera_info), "--frontend", "raw-ir", "--calibration",
                          str(tmp_path / "ir1.yaml"), "--out", str(out)]) == 0
    assert (out / "report.json").is_file() and "note:" not in capsys.readouterr().out


@pytest.mark.slow
def test_a_given_calibration_replaces_the_bags_with_a_printed_note(tmp_path, capsys):
    camera = read_camera_info_yaml(_yaml(tmp_path, CAMERA_CALIBRATION_YAML))
    with open_recording(SAMPLE) as rec:
        assert rec.rig.ir1 != camera and rec.ir1_calibration == "bag"
    with open_recording(SAMPLE, ir1_camera=camera) as rec:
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
