"""Bad input: every user mistake is a one-line InputError (the CLI prints it and exits 2, no traceback); a glitch a
run survives (one duplicated, out-of-order or malformed frame) is one warning line and the frame is skipped."""
from __future__ import annotations

import logging

import numpy as np
import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.bag_sync import MAX_BAD_RUN
from datasets.bag_writer import BagWriter
from datasets.errors import InputError
from datasets.layouts import LIBREALSENSE

IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
IR = "/camera/infra1/image_rect_raw"
PERIOD = 33_333_333


def _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, stamps, name="ir.bag", encoding="mono8", info=True,
            depth_encoding=None, broken=(), calibrated=True):
    """A realsense-ros ROS1 bag with IR frames at the given header stamps (bag time increases regardless)."""
    m = bag_msgs("ros1")
    cam = bag_rig.ir1
    messages = []
    for i, stamp in enumerate(stamps):
        bag_t = 1_000_000_000 + i * PERIOD
        pixels = np.full((cam.height, cam.width), i, np.uint8)
        msg = m.image(pixels, stamp, encoding, "camera_infra1_optical_frame")
        if i in broken:  # claims a taller image than its data holds
            msg = type(msg)(msg.header, msg.height + 4, msg.width, msg.encoding, 0, msg.step, msg.data)
        messages.append((IR, IMAGE, bag_t, msg))
        if info:
            ci = m.camera_info(cam, stamp, "camera_infra1_optical_frame")
            if not calibrated:
                ci = type(ci)(ci.header, ci.height, ci.width, ci.distortion_model, ci.D, np.zeros(9), ci.R, ci.P,
                              0, 0, ci.roi)
            messages.append(("/camera/infra1/camera_info", INFO, bag_t, ci))
        if depth_encoding:
            messages.append(("/camera/depth/image_rect_raw", IMAGE, bag_t,
                             m.image(pixels, stamp, depth_encoding, "camera_depth_optical_frame")))
    return bag_write_raw(tmp_path / name, messages)


def _good_stamps(n):
    return [2_000_000_000 + i * PERIOD for i in range(n)]


@pytest.fixture
def bad_bags(tmp_path, bag_msgs, bag_write_raw, bag_rig, bag_make_frames):
    """name -> (builder of a bad recording, text the error must contain)."""
    def real_bag():
        path = tmp_path / "real.bag"
        with BagWriter(path, bag_rig, layout=LIBREALSENSE) as w:
            for f in bag_make_frames(bag_rig, 30):
                w.write(f)
        return path

    def truncated_ros1():
        data = real_bag().read_bytes()
        path = tmp_path / "half.bag"
        path.write_bytes(data[:len(data) // 2])
        return path

    def truncated_ros2():
        path = tmp_path / "half2"
        with BagWriter(path, bag_rig, fmt="ros2") as w:
            for f in bag_make_frames(bag_rig, 30):
                w.write(f)
        mcap = next(path.glob("*.mcap"))
        mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
        return path

    def not_a_bag():
        path = tmp_path / "noise.bag"
        path.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
        return path

    def text_file():
        path = tmp_path / "notes.txt"
        path.write_text("not a recording\n")
        return path

    def folder_without_metadata():
        path = tmp_path / "empty_folder"
        path.mkdir()
        return path

    def no_ir_topic():
        m = bag_msgs("ros1")
        messages = [("/chatter", "std_msgs/msg/String", 1, m.types["std_msgs/msg/String"]("hi")),
                    ("/cam/left", IMAGE, 2, m.image(np.zeros((4, 4), np.uint8), 2, "mono8"))]
        return bag_write_raw(tmp_path / "no_ir.bag", messages)

    return {
        "missing path": (lambda: tmp_path / "nowhere.bag", "no such file or directory"),
        "not a bag": (not_a_bag, "not a bag"),
        "text file": (text_file, "not a bag"),
        "folder without metadata.yaml": (folder_without_metadata, "no metadata.yaml"),
        "truncated ROS1": (truncated_ros1, "truncated ROS1 bag"),
        "truncated ROS2": (truncated_ros2, "damaged or truncated"),
        "no IR topic": (no_ir_topic, "topics in the bag: /cam/left (sensor_msgs/msg/Image), /chatter"),
        "unknown encoding": (lambda: _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(3),
                                             encoding="bayer_rggb8"),
                             f"{IR}: unsupported image encoding 'bayer_rggb8'"),
        "8-bit depth": (lambda: _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(3),
                                        depth_encoding="mono8"),
                        "depth topic /camera/depth/image_rect_raw has encoding 'mono8'; expected 16UC1/mono16"),
        "missing camera_info": (lambda: _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(3),
                                                info=False),
                                f"no camera_info for ir topic {IR}"),
        "uncalibrated camera_info": (lambda: _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(3),
                                                     calibrated=False), "camera_info is uncalibrated"),
        "timestamps going backwards": (lambda: _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig,
                                                       _good_stamps(10)[::-1]),
                                       "IR frames in a row out of order or duplicated"),
        "duplicated timestamps": (lambda: _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig,
                                                  [2_000_000_000] * 10),
                                  "duplicated timestamp"),
    }


CASES = ["missing path", "not a bag", "text file", "folder without metadata.yaml", "truncated ROS1",
         "truncated ROS2", "no IR topic", "unknown encoding", "8-bit depth", "missing camera_info",
         "uncalibrated camera_info", "timestamps going backwards", "duplicated timestamps"]


def _read_all(path):
    with open_recording(path) as rec:
        return list(rec.frames())


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_input_error(bad_bags, case):
    build, expected = bad_bags[case]
    path = build()
    with pytest.raises(InputError) as info:
        _read_all(path)
    message = str(info.value)
    assert expected in message
    assert str(path) in message and "\n" not in message


@pytest.mark.parametrize("case", CASES)
def test_cli_info_exits_2_with_one_line_and_no_traceback(bad_bags, case, monkeypatch, capsys):
    build, expected = bad_bags[case]
    code = slam.cli.main(["info", str(build())])
    out = capsys.readouterr()
    assert code == 2
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("slam info: error: ") and expected in lines[0]
    assert "Traceback" not in out.err and out.out == ""


def test_unknown_topic_override_lists_the_image_topics(tmp_path, bag_msgs, bag_write_raw, bag_rig):
    path = _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(3))
    with pytest.raises(InputError, match=rf"--ir-topic /camera/infra9: no such topic.*image topics: {IR}"):
        open_recording(path, ir_topic="/camera/infra9")


def _warnings(caplog):
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]


@pytest.mark.parametrize("glitch,expected", [
    ("duplicated", "duplicated timestamp"), ("out-of-order", "out-of-order timestamp"),
])
def test_one_bad_stamp_is_a_warning_and_the_frame_is_skipped(tmp_path, bag_msgs, bag_write_raw, bag_rig, caplog,
                                                             glitch, expected):
    stamps = _good_stamps(8)
    stamps[4] = stamps[3] if glitch == "duplicated" else stamps[2]
    path = _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, stamps)
    with caplog.at_level(logging.WARNING):
        frames = _read_all(path)
    assert [int(f.ir[0, 0]) for f in frames] == [0, 1, 2, 3, 5, 6, 7]
    assert [f.index for f in frames] == list(range(7))
    warnings = _warnings(caplog)
    assert len(warnings) == 1 and expected in warnings[0] and "frame skipped" in warnings[0]
    assert "\n" not in warnings[0]


def test_a_malformed_frame_is_skipped_with_a_warning(tmp_path, bag_msgs, bag_write_raw, bag_rig, caplog):
    path = _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(6), broken={2})
    with caplog.at_level(logging.WARNING):
        frames = _read_all(path)
    assert [int(f.ir[0, 0]) for f in frames] == [0, 1, 3, 4, 5]
    warnings = _warnings(caplog)
    assert len(warnings) == 1 and IR in warnings[0] and "frame skipped" in warnings[0]


def test_many_malformed_frames_in_a_row_are_an_error(tmp_path, bag_msgs, bag_write_raw, bag_rig):
    broken = set(range(2, 2 + MAX_BAD_RUN))
    path = _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, _good_stamps(10), broken=broken)
    with pytest.raises(InputError, match=f"{MAX_BAD_RUN} IR frames in a row are unusable"):
        _read_all(path)


def test_dropped_frames_are_reported_and_the_run_goes_on(tmp_path, bag_msgs, bag_write_raw, bag_rig, caplog):
    stamps = _good_stamps(12)
    del stamps[8:10]  # two frames missing
    path = _ir_bag(tmp_path, bag_msgs, bag_write_raw, bag_rig, stamps)
    with caplog.at_level(logging.WARNING):
        frames = _read_all(path)
    assert len(frames) == 10
    warnings = _warnings(caplog)
    assert len(warnings) == 1 and "about 2 IR frame(s) dropped" in warnings[0]
