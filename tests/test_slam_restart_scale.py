"""A monocular map restarted after a loss takes its scale from the motion model, not from the scene's depth
(docs/denoiser-dark.md "Loops on the dark laps": on the dark laps a corner changes what the camera sees, and the depth
link halved the map's scale at two of SQ1 ELL's three restarts)."""
import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.sim.trajectories import decimate, make_trajectory
from frontend.features import Features
from slam.config import SlamConfig
from slam.geometry import invert, transform
from slam.initialisation import _restart_scale
from slam.results import TrackingState
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import Slam

CAM = D455_IR_640
CENTRE, HALF, TARGET = np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5])
BLANK = range(45, 48)


@pytest.fixture(scope="module")
def world():
    return make_room(n_landmarks=1500, seed=2)


def step_scale(slam: Slam, gt, frames: np.ndarray) -> float:
    """Median estimated step over true step (map units per metre) between consecutive tracked frames in `frames`."""
    est = slam.trajectory()
    at = np.searchsorted(gt.t, est.t)
    steps = [(k, at[k]) for k in range(1, len(at)) if at[k] == at[k - 1] + 1 and at[k] in frames]
    return float(np.median([np.linalg.norm(est.poses[k, :3, 3] - est.poses[k - 1, :3, 3])
                            / np.linalg.norm(gt.poses[i, :3, 3] - gt.poses[i - 1, :3, 3]) for k, i in steps]))


def run_nearer_after_loss(world, config: SlamConfig) -> tuple[Slam, object, list]:
    """SQ1 with a blackout; after it the room looks different (descriptors negated: no relocalisation) and only its
    nearer landmarks are seen (the nearest 60 % of each view), so the restarted map's median depth is smaller than
    the old map's at the loss."""
    gt = decimate(make_trajectory("sq1", CENTRE, HALF, TARGET, seed=1), 6)
    slam, results = Slam(CAM, "mono", config), []
    for i, frame in enumerate(sequence(world, CAM, gt, SensorModel(max_features=250), seed=3)):
        f = frame.features
        if i in BLANK:
            f = Features.empty(f.dim, f.binary, f.image_size)
        elif i > BLANK[-1]:
            ids = frame.landmark_ids
            z = np.full(len(ids), np.inf)
            z[ids >= 0] = transform(invert(gt.poses[i]), world.landmarks[ids[ids >= 0]])[:, 2]
            near = np.flatnonzero(z <= np.quantile(z[ids >= 0], 0.6))
            f = f.subset(near)
            f = Features(f.keypoints, f.scores, -f.descriptors, False, f.image_size)
        results.append(slam.process(frame.t, f))
    slam.finish()
    return slam, gt, results


def test_a_map_restarted_after_a_loss_keeps_the_scale_when_the_scene_comes_nearer(world):
    slam, gt, results = run_nearer_after_loss(world, SlamConfig())
    back = next(i for i in range(BLANK[-1] + 1, len(results)) if results[i].state is TrackingState.OK)
    assert results[back].reinitialised and slam.stats.n_relocalisations == 0
    before = step_scale(slam, gt, np.arange(BLANK[0] - 15, BLANK[0]))
    after = step_scale(slam, gt, np.arange(back + 2, back + 17))
    assert 0.85 < after / before < 1.15
    # the scene's depth as the link: the restarted map is smaller by about the depth ratio
    slam, gt, results = run_nearer_after_loss(world, SlamConfig(reinit_scale_from_motion=False))
    back = next(i for i in range(BLANK[-1] + 1, len(results)) if results[i].state is TrackingState.OK)
    assert step_scale(slam, gt, np.arange(back + 2, back + 17)) / before < 0.85


def test_the_depth_scale_stands_where_the_motion_model_barely_moved():
    assert _restart_scale(0.5, travelled=0.2, baseline=1.0) == pytest.approx(0.2)  # within the agreement factor
    assert _restart_scale(0.5, travelled=0.01, baseline=1.0) == 0.5  # a camera that stopped before the loss
    assert _restart_scale(0.5, travelled=0.0, baseline=1.0) == 0.5  # no motion model
