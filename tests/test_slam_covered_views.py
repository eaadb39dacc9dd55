"""RGB-D at 5 fps with `keyframe_view_overlap`: a view the reference keyframe already covers makes no keyframe, however few points the frame
matches. Counting the reference's points made every 5 fps frame a keyframe (2962 of 2973 on a 10-minute drive;
docs/tracker-speed.md "Keyframes on a revisit")."""
import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.sim.trajectories import make_trajectory
from datasets.trajectory import Trajectory
from slam.config import SlamConfig
from slam.evaluation import ate, path_length
from slam.keyframing import keyframe_due, view_overlap
from slam.results import TrackingState
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import Slam

CAM = D455_IR_640
SENSOR = SensorModel(max_features=400, pixel_noise=1.0, descriptor_noise=0.5, outlier_fraction=0.1)


def test_view_overlap_is_the_share_of_the_frames_depth_the_reference_sees():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [CAM.width - 1, CAM.height - 1], (200, 2)).astype(np.float32)
    depth = rng.uniform(1.0, 3.0, 200)
    depth[:20] = 0  # no depth: not counted
    here = np.eye(4)
    assert view_overlap(CAM.K, (CAM.width, CAM.height), here, here, uv, depth) == 1.0
    turned = np.eye(4)
    turned[:3, :3] = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # 90° about y: the reference looks elsewhere
    assert view_overlap(CAM.K, (CAM.width, CAM.height), turned, here, uv, depth) == 0.0
    aside = np.eye(4)
    aside[0, 3] = 1.0  # a metre to the side: the near keypoints leave the reference's image
    share = view_overlap(CAM.K, (CAM.width, CAM.height), aside, here, uv, depth)
    assert 0.0 < share < 0.8
    assert view_overlap(CAM.K, (CAM.width, CAM.height), here, here, uv, np.zeros(200)) == 1.0


def test_an_uncovered_view_makes_a_keyframe_after_the_shortest_interval_only():
    c = SlamConfig(keyframe_view_overlap=0.8)
    assert not keyframe_due(0.2, 50, 500, c, view_overlap=0.95)  # few matches, but the reference sees the view
    assert keyframe_due(0.2, 50, 500, c, view_overlap=0.5)
    assert not keyframe_due(0.1, 50, 500, c, view_overlap=0.5)  # not sooner than the shortest interval
    assert keyframe_due(2.0, 50, 500, c, view_overlap=0.95)  # the longest interval
    assert keyframe_due(0.2, 50, 500, c)  # monocular: the tracked share of the reference's points


def test_rgbd_at_5_fps_makes_keyframes_only_where_the_map_does_not_cover_the_view():
    world = make_room(n_landmarks=3000, seed=2)
    full = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5]), seed=1)
    at_5_fps = np.arange(0, len(full.t), 6)
    at_5_fps = at_5_fps[full.t[at_5_fps] - full.t[0] <= 15.0]
    gt = Trajectory(full.t[at_5_fps], full.poses[at_5_fps])
    assert np.median(np.diff(gt.t)) == pytest.approx(0.2, rel=0.05)
    slam = Slam(CAM, "rgbd", SlamConfig(keyframe_view_overlap=0.8))
    results = [slam.process(f.t, f.features, f.depth) for f in sequence(world, CAM, gt, SENSOR, seed=3,
                                                                         with_depth=True)]
    assert all(r.state is TrackingState.OK for r in results)
    n_kf = sum(r.is_keyframe for r in results)
    # 14 of 76 here (0.027 % of path); counting the reference's points made 75 (0.036 %)
    assert 3 <= n_kf <= len(results) / 4, n_kf
    result = ate(gt, slam.trajectory(), "se3")
    assert result.stats.rmse < 0.001 * path_length(gt), result.stats.rmse
