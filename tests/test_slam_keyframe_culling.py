import dataclasses

import numpy as np
import pytest

from datasets.sim.trajectories import decimate, make_trajectory
from frontend.features import Features
from slam.config import SlamConfig
from slam.evaluation import ate
from slam.keyframe_culling import cull_keyframes, is_redundant
from slam.map import Map
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import Slam
from tests.test_slam_system import CAM, CENTRE, HALF, TARGET


def features(n):
    return Features(np.zeros((n, 2), np.float32), np.ones(n, np.float32), np.zeros((n, 32), np.uint8), True,
                    (640, 480))


def chain_map(n_kf=6, n_points=20):
    """Keyframe 0 makes the points; keyframes 1-4 see all of them; keyframe 5 sees half and makes its own."""
    m = Map(32, True)
    for k in range(n_kf):
        T = np.eye(4)
        T[0, 3] = 0.1 * k
        m.add_keyframe(k, float(k), T, features(2 * n_points))
    shared = m.add_points(m.keyframes[0], np.arange(n_points), np.random.default_rng(0).normal(0, 1, (n_points, 3)))
    for k in range(1, 5):
        m.add_observations(m.keyframes[k], np.arange(n_points), shared)
    m.add_observations(m.keyframes[5], np.arange(n_points // 2), shared[: n_points // 2])
    own = m.add_points(m.keyframes[5], np.arange(n_points, 2 * n_points), np.ones((n_points, 3)))
    return m, shared, own


def test_a_keyframe_whose_points_others_see_is_culled_and_leaves_no_trace():
    m, shared, own = chain_map()
    assert is_redundant(m, m.keyframes[2], 3, 0.9)
    assert not is_redundant(m, m.keyframes[5], 3, 0.9)  # half its points are its own
    culled = cull_keyframes(m, m.keyframes[4], protected={0}, min_observers=3, share=0.9, min_point_views=1)
    gone = {c.kf_id for c in culled}
    # 1, 2 and 3 each see points 4 others see; once two are culled the rest no longer are redundant
    assert gone and gone <= {1, 2, 3} and 0 not in gone and 4 not in gone
    for k in gone:
        kf = m.keyframes[k]
        assert kf.culled and not m.kf_alive[k] and len(kf.features) == 0
        assert not np.any(m.obs_alive & (m.obs_kf == k))
    assert not np.isin(m.points.ref_kf[m.points.alive], list(gone)).any()
    half = len(shared) // 2  # the counts follow the observations (keyframe 5 sees the first half too)
    assert np.all(m.points.n_obs[shared[:half]] == 6 - len(gone)) and np.all(m.points.n_obs[shared[half:]] == 5 - len(gone))
    assert all(is_redundant(m, m.keyframes[k], 3, 0.9) is False for k in (1, 2, 3) if k not in gone)


def test_protected_keyframes_are_never_culled():
    m, _, _ = chain_map()
    assert cull_keyframes(m, m.keyframes[4], protected={0, 1, 2, 3}, min_observers=3, share=0.9,
                          min_point_views=1) == []


@pytest.mark.slow
def test_culling_bounds_the_keyframes_of_a_revisited_room_and_keeps_the_trajectory():
    """RGB-D twice round the same square at 15 fps: culling leaves fewer keyframes, every tracked frame keeps its
    pose (re-based on the culled keyframe's parent) and the error stays where it was without culling."""
    world = make_room(n_landmarks=1500, seed=2)
    gt = decimate(make_trajectory("sq2", CENTRE, HALF, TARGET, seed=1), 2)
    runs = {}
    for culling in (False, True):
        slam = Slam(CAM, "rgbd", dataclasses.replace(SlamConfig(), keyframe_culling=culling))
        for frame in sequence(world, CAM, gt, SensorModel(max_features=250), seed=3, with_depth=True):
            slam.process(frame.t, frame.features, frame.depth)
        slam.finish()
        runs[culling] = slam
    off, on = runs[False], runs[True]
    assert on.stats.n_keyframes_culled > 0.2 * off.stats.n_keyframes
    assert len(on.trajectory().t) == len(off.trajectory().t)
    err_off = ate(gt, off.trajectory(), "se3").stats.rmse
    err_on = ate(gt, on.trajectory(), "se3").stats.rmse
    assert err_on <= 1.25 * err_off + 0.005
    m = on.map
    assert not np.isin(m.obs_kf[m.obs_alive], np.flatnonzero(~m.kf_alive)).any()


def test_compaction_drops_the_dead_and_keeps_what_every_keyframe_sees():
    m, shared, own = chain_map()
    m.remove_points(shared[:5])
    cull_keyframes(m, m.keyframes[4], protected={0}, min_observers=3, share=0.9, min_point_views=1)
    seen = {kf.id: m.points.position[m.keyframe_points(kf)].copy() for kf in m.keyframes if not kf.culled}
    covisible = {k: m.covisible(m.keyframes[k]) for k in seen}
    n_obs = {k: m.points.n_obs[m.keyframe_points(m.keyframes[k])].copy() for k in seen}
    version = m.version
    remap = m.compact()
    assert m.points.alive.all() and m.obs_alive.all() and len(m.points) == len(shared) + len(own) - 5
    assert np.all(remap[shared[:5]] == -1)
    assert m.version > version
    for k, X in seen.items():
        kf = m.keyframes[k]
        assert np.array_equal(m.points.position[m.keyframe_points(kf)], X)
        assert np.array_equal(m.points.n_obs[m.keyframe_points(kf)], n_obs[k])
        ids, counts = m.covisible(kf)
        assert np.array_equal(ids, covisible[k][0]) and np.array_equal(counts, covisible[k][1])
        rows = np.flatnonzero(m.obs_kf == k)
        assert np.array_equal(kf.point_ids[m.obs_kp[rows]], m.obs_point[rows])
