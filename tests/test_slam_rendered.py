"""SLAM on a short rendered sequence: test-office SQ1 at 5 fps and 320×240, as `slam bench --quick` runs it.

The simulator's clean target (no dots, no noise) is the upper bound of what any denoiser can hand the tracker, so
monocular initialisation and tracking through the first corner must work on it, and RGB-D with the rendered depth.
Thresholds tuned on ideal synthetic features alone gave DNI here (few keypoints, fast turns, forward motion).
"""
import numpy as np
import pytest
import torch

from datasets.sim.lighting import lighting_preset
from datasets.sim.render import Renderer
from datasets.sim.rig import d455_rig
from datasets.sim.scenes import make_scene
from datasets.sim.trajectories import RobotMotion, decimate, make_trajectory
from datasets.trajectory import Trajectory
from frontend.registry import make_extractor
from slam.config import SlamConfig
from slam.evaluation import ate, path_length
from slam.results import TrackingState
from slam.system import Slam

N_FRAMES = 40  # 8 s at 5 fps: the start (forward motion), the first corner (9° a frame) and the next side


@pytest.fixture(scope="module")
def rendered():
    torch.set_num_threads(1)
    scene = make_scene("test-office")
    path = make_trajectory("sq1", scene.drive_area.centre, scene.drive_area.half_side, scene.fb_target, RobotMotion(),
                           seed=0)
    path = decimate(path, 6)
    gt = Trajectory(path.t[:N_FRAMES], path.poses[:N_FRAMES])
    rig = d455_rig(0.5)
    renderer = Renderer(scene, rig, lighting_preset("ll"), device_seed=0)
    extractor = make_extractor("orb", top_k=1000)
    frames = []
    for i, pose in enumerate(gt.poses):
        sim = renderer.render(pose, frame_seed=i)
        frames.append((extractor.extract(sim.clean), sim.depth))
    return rig.ir1, gt, frames


def run(rendered, mode):
    camera, gt, frames = rendered
    slam = Slam(camera, mode, SlamConfig(loop_closure=False))
    results = [slam.process(t, features, depth if mode == "rgbd" else None)
               for t, (features, depth) in zip(gt.t, frames)]
    return slam, gt, results


def test_monocular_initialises_early_and_tracks_the_corner(rendered):
    slam, gt, results = run(rendered, "mono")
    ok = np.array([r.state is TrackingState.OK for r in results])
    start = int(np.argmax(ok))
    assert ok.any() and results[start].initialised and start <= 10
    assert ok[start:].mean() >= 0.9
    traj = slam.trajectory()
    assert ate(gt, traj, "sim3").stats.rmse < 0.03 * path_length(gt)


def test_rgbd_initialises_on_the_first_frame_and_tracks_every_frame(rendered):
    slam, gt, results = run(rendered, "rgbd")
    assert results[0].initialised
    assert all(r.state is TrackingState.OK for r in results)
    assert slam.stats.n_keyframes > N_FRAMES // 10 + 1  # keyframes as the view changes, not only every 10 frames
    rigid = ate(gt, slam.trajectory(), "se3")
    assert rigid.stats.rmse < 0.01 * path_length(gt)
