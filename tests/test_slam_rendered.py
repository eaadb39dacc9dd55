"""SLAM on a short rendered sequence: test-office SQ1 at 5 fps and 320×240, as `slam bench --quick` runs it.

The simulator's clean target (no dots, no noise) is the upper bound of what any denoiser can hand the tracker, so
monocular initialisation and tracking through the first corner must work on it, and RGB-D with the rendered depth.
Thresholds tuned on ideal synthetic features alone gave DNI here (few keypoints, fast turns, forward motion). On the
same frames lit by the projector alone (low light) and denoised by the shipped CLEAR-IR, monocular tracking needs
the images themselves (optical flow) as well as the descriptors.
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
    frames, dark, clean = [], [], []
    for i, pose in enumerate(gt.poses):
        sim = renderer.render(pose, frame_seed=i)
        frames.append((extractor.extract(sim.clean), sim.depth))
        dark.append(sim.ir)
        clean.append(sim.clean)
    return rig.ir1, gt, frames, dark, clean


def run(rendered, mode):
    camera, gt, frames, _, _ = rendered
    slam = Slam(camera, mode, SlamConfig(loop_closure=False))
    results = [slam.process(t, features, depth if mode == "rgbd" else None)
               for t, (features, depth) in zip(gt.t, frames)]
    return slam, gt, results


@pytest.mark.slow
def test_monocular_initialises_early_and_tracks_the_corner(rendered):
    slam, gt, results = run(rendered, "mono")
    ok = np.array([r.state is TrackingState.OK for r in results])
    start = int(np.argmax(ok))
    assert ok.any() and results[start].initialised and start <= 10
    assert ok[start:].mean() >= 0.9
    traj = slam.trajectory()
    assert ate(gt, traj, "sim3").stats.rmse < 0.03 * path_length(gt)


@pytest.mark.slow
def test_rgbd_initialises_on_the_first_frame_and_tracks_every_frame(rendered):
    slam, gt, results = run(rendered, "rgbd")
    assert results[0].initialised
    assert all(r.state is TrackingState.OK for r in results)
    assert slam.stats.n_keyframes > N_FRAMES // 10 + 1  # keyframes as the view changes, not only every 10 frames
    rigid = ate(gt, slam.trajectory(), "se3")
    assert rigid.stats.rmse < 0.01 * path_length(gt)


@pytest.mark.slow
def test_optical_flow_follows_a_capped_spread_of_the_map_points_and_still_tracks(rendered, monkeypatch):
    import slam.system

    camera, gt, frames, _, clean = rendered
    followed = []

    def counting_follow(previous, current, uv, *args, **kwargs):
        followed.append(len(uv))
        return slam.optical_flow.follow(previous, current, uv, *args, **kwargs)

    monkeypatch.setattr(slam.system, "follow", counting_follow)
    runs = {}
    for cap in (10**6, 60):
        followed.clear()
        config = SlamConfig(loop_closure=False, flow_max_points=cap)
        slam_ = Slam(camera, "mono", config)
        results = [slam_.process(t, features, None, image) for t, (features, _), image in zip(gt.t, frames, clean)]
        runs[cap] = (max(followed), np.mean([r.state is TrackingState.OK for r in results]), slam_.trajectory())
    limit = 60 + SlamConfig().flow_candidates
    assert runs[10**6][0] > limit >= runs[60][0]  # the cap bound: clean frames see more map points than that
    _, tracked, trajectory = runs[60]
    assert tracked >= 0.85  # the descriptors find the rest of the local map from the followed pose
    assert ate(gt, trajectory, "sim3").stats.rmse < 0.03 * path_length(gt)


@pytest.fixture(scope="module")
def denoised(rendered):
    from denoise.registry import make_denoiser

    camera, gt, _, dark, _ = rendered
    denoiser, extractor = make_denoiser("clear-ir"), make_extractor("orb", top_k=1000)
    images = [denoiser(ir) for ir in dark]
    return camera, gt, [(extractor.extract(im), im) for im in images]


def step_scale(gt, traj) -> np.ndarray:
    """Per tracked step: estimated length over true length (constant when the map keeps its scale)."""
    idx = np.searchsorted(gt.t, traj.t)
    est = np.linalg.norm(np.diff(traj.poses[:, :3, 3], axis=0), axis=1)
    true = np.linalg.norm(np.diff(gt.poses[idx, :3, 3], axis=0), axis=1)
    return est / np.maximum(true, 1e-9)


def shrink(gt, trajectory) -> float:
    """Step scale over the last third of the tracked steps against the first third's: 1 for a map that keeps its
    scale."""
    scale = step_scale(gt, trajectory)
    third = len(scale) // 3
    return float(np.median(scale[-third:]) / np.median(scale[:third]))


def run_dark(denoised, with_images: bool, **config):
    camera, gt, frames = denoised
    slam = Slam(camera, "mono", SlamConfig(loop_closure=False, **config))
    results = [slam.process(t, features, None, image if with_images else None)
               for t, (features, image) in zip(gt.t, frames)]
    return np.mean([r.state is TrackingState.OK for r in results]), slam.trajectory()


@pytest.mark.slow
def test_monocular_on_denoised_dark_frames_tracks_more_with_optical_flow(denoised):
    tracked_flow, _ = run_dark(denoised, True)
    tracked_descriptors, _ = run_dark(denoised, False)
    assert tracked_flow >= 0.65 and tracked_flow > tracked_descriptors + 0.1


@pytest.mark.slow
def test_points_made_from_followed_candidates_keep_the_monocular_scale(denoised):
    gt = denoised[1]
    # new points from the followed candidates only (the rule for frames whose descriptors confirm few followed
    # points) against descriptor matches along epipolar lines, whose look-alikes that pass the parallax test lie too
    # near: the map shrinks onto the camera (to 0.07 of its first scale here)
    _, followed = run_dark(denoised, True, flow_descriptor_share=2.0)
    _, described = run_dark(denoised, False)
    assert shrink(gt, followed) > 0.5 and shrink(gt, described) < 0.5 * shrink(gt, followed)
