"""RGB-D at 30 Hz: keyframes at most every keyframe_min_interval_s (not every frame), and the depth pose holding
against dark-IR-like features whose projector dots drift too slowly to be told from the scene frame to frame
(docs/tracker-speed.md "Fewer RGB-D keyframes")."""
import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.sim.trajectories import make_trajectory
from datasets.trajectory import Trajectory
from frontend.features import Features
from slam.config import SlamConfig
from slam.evaluation import ate, path_length
from slam.results import TrackingState
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import Slam

CAM = D455_IR_640
DARK = SensorModel(max_features=120, pixel_noise=2.0, descriptor_noise=0.8, outlier_fraction=0.3)


@pytest.fixture(scope="module")
def world():
    return make_room(n_landmarks=1500, seed=2)


def drifting_dots(n: int, dim: int, px_per_s: float, seed: int = 7):
    """A features hook adding n projector dots: each keeps its own descriptor and creeps across the image at
    `px_per_s` (dots shift with the depth they land on), slower than the image-fixed test's 2 px per 0.2 s can
    tell from a still camera yet faster than nothing."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([40, 40], [CAM.width - 40, CAM.height - 40], (n, 2))
    heading = rng.uniform(0, 2 * np.pi, n)
    velocity = px_per_s * np.column_stack([np.cos(heading), np.sin(heading)])
    desc = rng.standard_normal((n, dim)).astype(np.float32)

    def hook(t, f):
        noisy = desc + 0.3 / np.sqrt(dim) * rng.standard_normal(desc.shape).astype(np.float32)
        noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
        at = (xy + velocity * t + 0.3 * rng.standard_normal(xy.shape)).astype(np.float32)
        return Features(np.vstack([f.keypoints, at]), np.r_[f.scores, np.full(n, f.scores.min())],
                        np.vstack([f.descriptors, noisy]), f.binary, f.image_size)
    return hook


def run_30hz(world, seconds: float, config: SlamConfig = SlamConfig()):
    full = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5]), seed=1)
    keep = full.t - full.t[0] <= seconds
    gt = Trajectory(full.t[keep], full.poses[keep])
    assert np.median(np.diff(gt.t)) == pytest.approx(1 / 30, rel=0.05)
    hook = drifting_dots(300, world.descriptors.shape[1], px_per_s=12.0)
    slam = Slam(CAM, "rgbd", config)
    results = [slam.process(f.t, hook(f.t - gt.t[0], f.features), f.depth)
               for f in sequence(world, CAM, gt, DARK, seed=3, with_depth=True)]
    return slam, gt, results


@pytest.mark.slow
def test_rgbd_at_30_hz_keyframes_a_third_of_the_frames_at_most_and_follows_the_path(world):
    """At 30 Hz with few, noisy scene matches the tracked share is under the ratio on every frame, which made every
    frame a keyframe; the 0.2 s minimum allows one in six. With an older reference the creeping dots outvoted the
    depth (the features' pose stood where the reference keyframe was): the ICP pose must stand."""
    slam, gt, results = run_30hz(world, 4.0)
    assert all(r.state is TrackingState.OK for r in results)
    n_kf = sum(r.is_keyframe for r in results)
    assert n_kf <= len(results) / 3, n_kf
    result = ate(gt, slam.trajectory(), "se3")
    # 0.12 % of path here; a keyframe every frame gave 0.72 %, the 0.2 s minimum with the features' pose let stand
    # 1.3 % (main at 05315dd)
    assert result.stats.rmse < 0.003 * path_length(gt), result.stats.rmse
    assert 0.95 < path_length(result.aligned) / path_length(gt) < 1.05
    assert slam.stats.n_depth_posed >= 0.95 * len(results)
