import os
import shutil
import subprocess

import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.sim.trajectories import make_trajectory
from viz.rerun_log import RunLogger

os.environ.setdefault("RERUN_TELEMETRY", "false")


def test_recording_is_written_atomically_and_verifies(tmp_path):
    traj = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3, 0, 0.5]))
    out = tmp_path / "run.rrd"
    img = np.random.default_rng(0).integers(0, 255, (480, 640), dtype=np.uint8)
    with RunLogger(out, D455_IR_640) as log:
        for i in range(0, 30, 3):
            kp = np.random.default_rng(i).uniform(0, 400, (50, 2))
            log.log_frame(i, traj.t[i], img, img, kp, traj.poses[i], "OK", {"extract": 12.0, "track": 3.0},
                          matches=(kp, kp + 2), n_inliers=40)
        log.log_ground_truth(traj.positions)
        log.log_errors(traj.t[0:30:3], np.full(10, 0.01))
        log.log_map(30, traj.t[30], np.random.default_rng(1).normal(size=(100, 3)))
        log.log_loop(30, traj.t[30], [(traj.positions[0], traj.positions[29])])
        assert not out.exists(), "the .rrd appears only once complete"
    assert out.stat().st_size > 10_000
    assert not list(tmp_path.glob(".*tmp*"))
    rerun_cli = shutil.which("rerun")
    if rerun_cli is None:
        pytest.skip("rerun CLI not on PATH")
    res = subprocess.run([rerun_cli, "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
