"""The live-camera path (`slam run --live`, datasets/live.py) driven by pyrealsense2's playback device on a
librealsense bag this project writes: the frames it delivers, the frames it drops when the run is slower than the
camera, and a whole SLAM run over it. Without a camera the commands say so on one line."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.layouts import LIBREALSENSE

rs = pytest.importorskip("pyrealsense2", exc_type=ImportError)

from datasets.live import LiveCamera  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "test-office_sq1_ell" / "seq.bag"
N = 12  # frames at the sample's 10 fps: 1.2 s of playback


@pytest.fixture(scope="module")
def camera_bag(tmp_path_factory) -> tuple[Path, list]:
    """The sample's first frames as realsense-viewer would record them, and those frames."""
    path = tmp_path_factory.mktemp("live") / "viewer.bag"
    with open_recording(SAMPLE) as rec:
        frames = [f for f, _ in zip(rec.frames(color=False, ir2=False), range(N))]
        with BagWriter(path, rec.rig, layout=LIBREALSENSE, fps=10.0, streams=["ir", "depth"]) as writer:
            for frame in frames:
                writer.write(frame)
    return path, frames


def _read(path: Path, delay_s: float = 0.0):
    with LiveCamera(playback=path, timeout_s=2.0) as camera:
        got = []
        for frame in camera.frames():
            got.append(frame)
            time.sleep(delay_s)
        return got, camera.dropped, camera.rig


def test_the_camera_path_delivers_the_recorded_frames_and_rig(camera_bag):
    path, want = camera_bag
    got, dropped, rig = _read(path)
    assert len(got) + dropped == N and len(got) >= N - 2  # real-time playback: a loaded machine may lose one
    with open_recording(SAMPLE) as rec:
        cam = rec.rig.ir1
    assert (rig.ir1.width, rig.ir1.height) == (cam.width, cam.height)
    assert (rig.ir1.fx, rig.ir1.fy, rig.ir1.cx, rig.ir1.cy) == pytest.approx((cam.fx, cam.fy, cam.cx, cam.cy), abs=1e-4)
    by_time = {round(f.t, 3): f for f in want}
    for frame in got:
        source = by_time[round(frame.t, 3)]
        assert np.array_equal(frame.ir, source.ir) and np.array_equal(frame.depth, source.depth)


def test_a_run_slower_than_the_camera_drops_frames_instead_of_queueing_them(camera_bag):
    path, _ = camera_bag
    got, dropped, _ = _read(path, delay_s=0.3)  # three frame periods a frame
    assert dropped >= N // 2 and len(got) + dropped == N
    assert all(b.t - a.t >= 0.15 for a, b in zip(got, got[1:]))  # each one the newest when asked for


@pytest.mark.slow
def test_slam_runs_on_the_camera_path_and_reports_the_drops(camera_bag, tmp_path):
    from slam.pipeline import run_recording
    from slam.run_options import RunOptions

    path, _ = camera_bag
    out = tmp_path / "live"
    report = run_recording(Path("camera"), out, RunOptions(frontend="raw-ir", mode="auto"),
                           source=LiveCamera(playback=path, timeout_s=2.0))
    assert report.mode == "rgbd" and report.mode_choice == "auto: the recording has depth aligned to IR1"
    assert report.frames + report.frames_dropped == N and report.tracked == report.frames
    assert f"| frames dropped (the camera outran the run) | {report.frames_dropped} |" in (out / "report.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["run", "--live"], "no RealSense camera is connected"),
    (["record", "out.bag"], "no RealSense camera is connected"),
    (["run"], "give a bag, or --live for a connected camera"),
    (["run", str(SAMPLE), "--live"], "give a bag or --live, not both"),
    (["run", str(SAMPLE), "--record", "seen.bag"], "--record is for --live runs"),
    (["run", "--live", "--calibration", "ir1.yaml"], "--gt and --calibration are for bags"),
    (["record", "out.txt"], "expected a file name ending in .bag"),
])
def test_without_a_camera_the_commands_say_so_on_one_line(tmp_path, monkeypatch, capsys, argv, message):
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense camera is connected")
    monkeypatch.chdir(tmp_path)
    assert slam.cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out.bag").exists()


def test_the_colour_camera_and_its_extrinsics_come_through(tmp_path, bag_rig, bag_make_frames):
    path = tmp_path / "colour.bag"
    with BagWriter(path, bag_rig, layout=LIBREALSENSE) as writer:
        for frame in bag_make_frames(bag_rig, 3):
            writer.write(frame)
    camera = LiveCamera(playback=path, color=True)
    try:
        assert set(camera.streams) == {"ir", "depth", "color"}
        c = bag_rig.color
        assert (camera.rig.color.fx, camera.rig.color.cy) == pytest.approx((c.fx, c.cy), abs=1e-4)
        np.testing.assert_allclose(camera.rig.T_ir1_color, bag_rig.T_ir1_color, atol=1e-6)
    finally:
        camera.close()
