"""bench/looped_recording.py and bench/memory_growth.py: the long stand-in recording and the memory figures."""
import numpy as np
import pytest

from bench.looped_recording import loop_recording
from bench.memory_growth import MemoryRun, table
from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.camera import Camera, Rig
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.trajectory import Trajectory, write_tum


def _lap(path, n=4, fps=5.0):
    rig = Rig(ir1=Camera(64, 48, 50.0, 50.0, 32.0, 24.0))
    rng = np.random.default_rng(0)
    with BagWriter(path, rig, fps=fps) as w:
        for i in range(n):
            w.write(Frame(t=10.0 + i / fps, ir=rng.integers(0, 256, (48, 64), dtype=np.uint8),
                          depth=np.full((48, 64), 1000 + i, np.uint16), emitter_on=True, index=i))
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, 0, 3] = np.arange(n) * 0.1
    write_tum(path.parent / "groundtruth.tum", Trajectory(10.0 + np.arange(n) / fps, poses))


def test_a_looped_recording_plays_the_lap_again_with_time_running_on(tmp_path):
    (tmp_path / "lap").mkdir()
    _lap(tmp_path / "lap" / "seq.bag")
    (tmp_path / "long").mkdir()
    assert loop_recording(tmp_path / "lap" / "seq.bag", tmp_path / "long" / "seq.bag", laps=3) == 12
    with open_recording(tmp_path / "long" / "seq.bag") as rec:
        frames = list(rec.frames(color=False, ir2=False))
        gt = rec.ground_truth
    t = np.array([f.t for f in frames])
    assert np.allclose(np.diff(t), 0.2)  # the step from a lap's last frame to the next lap's first is a frame's
    assert [int(f.depth[0, 0]) for f in frames] == [1000, 1001, 1002, 1003] * 3
    assert np.array_equal(frames[5].ir, frames[1].ir) and all(f.emitter_on for f in frames)
    assert np.allclose(gt.t, t) and np.allclose(gt.positions[:, 0], np.tile(np.arange(4) * 0.1, 3))


def test_a_looped_recording_needs_a_lap_and_its_ground_truth(tmp_path):
    (tmp_path / "lap").mkdir()
    _lap(tmp_path / "lap" / "seq.bag")
    with pytest.raises(InputError, match="--laps 0"):
        loop_recording(tmp_path / "lap" / "seq.bag", tmp_path / "out.bag", laps=0)
    (tmp_path / "lap" / "groundtruth.tum").unlink()
    with pytest.raises(InputError, match="no ground truth"):
        loop_recording(tmp_path / "lap" / "seq.bag", tmp_path / "out.bag", laps=2)


def test_the_memory_table_compares_each_length_with_the_shortest_and_leaves_out_the_ends():
    samples = [(0.0, 100.0), (10.0, 600.0)] + [(t, 600.0 + (t - 10.0)) for t in range(11, 91)] + [(100.0, 900.0)]
    long = MemoryRun("rgbd", 1000, 990.0, samples, 1000, 50000, 1.5)
    short = MemoryRun("rgbd", 100, 900.0, [(0.0, 100.0), (10.0, 600.0), (100.0, 610.0)], 100, 5000, 2.0)
    # 10 % and 90 % of 100 s: 610 and 690 MiB, over 0.8 of 1000 frames
    assert long.growth_per_100_frames() == pytest.approx(80.0 / 800 * 100)
    rows = table([long, short]).splitlines()
    assert rows[2].startswith("| rgbd | 100 | 900 | +0.0% |") and rows[3].startswith("| rgbd | 1000 | 990 | +10.0% |")
