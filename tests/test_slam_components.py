"""Unit tests of the SLAM building blocks: matching, two-view geometry, pose refinement, map bookkeeping,
bag-of-words vocabulary and the robust pose graph."""
import itertools

import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.errors import InputError
from datasets.sim.trajectories import decimate, make_trajectory
from datasets.trajectory import Trajectory
from frontend.features import Features
from frontend.matching import best_per_group
from slam.depth import depth_at_keypoints
from slam.evaluation import ate
from slam.geometry import adjoint, invert, project, rotation_angle, se3_exp, similarity, split_similarity
from slam.loop_consistency import LoopMeasurement, consistency_graph, maximum_clique
from slam.map import Map
from slam.matcher import NearestNeighbourMatcher, radius_pairs
from slam.place_recognition import KeyframeDatabase
from slam.pose_graph import PoseGraphEdge, optimise_pose_graph, relative
from slam.pose_refinement import pnp_ransac, refine_pose
from slam.two_view import reconstruct
from slam.vocabulary import Vocabulary, build_vocabulary

K = D455_IR_640.K


def unit_rows(rng, n, d=64):
    x = rng.normal(size=(n, d)).astype(np.float32)
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def noisy(rng, d, sigma=0.2):
    x = d + sigma * rng.normal(size=d.shape).astype(np.float32) / np.sqrt(d.shape[1])
    return (x / np.linalg.norm(x, axis=1, keepdims=True)).astype(np.float32)


# ---- matching ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("radius", [9.0, 60.0])  # through the grid's candidates; testing every pair (wide radius)
def test_radius_pairs_equal_brute_force(radius):
    rng = np.random.default_rng(0)
    q, t = rng.uniform(0, 200, (300, 2)).astype(np.float32), rng.uniform(0, 200, (200, 2))
    iq, it = radius_pairs(q, t, radius)
    d = np.sqrt(((q[:, None].astype(np.float64) - t[None]) ** 2).sum(2))
    assert iq.dtype == it.dtype == np.int64
    assert sorted(zip(iq.tolist(), it.tolist())) == sorted(map(tuple, np.argwhere(d <= radius).tolist()))
    assert np.all(np.diff(it) >= 0)  # train-major: what lets best_per_group skip its sort


@pytest.mark.parametrize("grouped", [True, False])
def test_best_per_group_takes_the_first_pair_at_each_minimum(grouped):
    """Integer (Hamming) distances tie often; both paths (segment minima on grouped pairs, a sort otherwise) must
    pick, per group, the earliest pair at the smallest distance and report the runner-up as a lexsort does."""
    rng = np.random.default_rng(3)
    group = rng.integers(0, 300, 4000)
    group = np.sort(group) if grouped else group
    dist = rng.integers(0, 6, 4000).astype(np.float32)
    pick, d1, d2 = best_per_group(group, dist)
    order = np.lexsort((np.arange(len(group)), dist, group))
    g = group[order]
    first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    has_second = np.r_[g[first[:-1] + 1] == g[first[:-1]], first[-1] + 1 < len(g) and g[-1] == g[first[-1]]]
    assert np.array_equal(pick, order[first]) and np.array_equal(d1, dist[order[first]])
    assert np.array_equal(d2, np.where(has_second, dist[order[np.minimum(first + 1, len(g) - 1)]], np.inf))


def test_matcher_finds_true_partners_and_is_one_to_one():
    rng = np.random.default_rng(1)
    train = unit_rows(rng, 400)
    perm = rng.permutation(400)
    query = noisy(rng, train[perm])  # query i is train perm[i]
    m = NearestNeighbourMatcher()
    pairs = m.match(query, train)
    assert len(pairs) > 380 and np.all(perm[pairs[:, 0]] == pairs[:, 1])
    # guided: each train point predicted 3 px from its keypoint, among decoys nearby
    xy_train = rng.uniform(0, 600, (400, 2))
    xy_query = xy_train[perm] + rng.normal(0, 3, (400, 2))
    guided = m.match_guided(query, xy_query, train, xy_train, radius=12.0)
    assert len(guided) > 380 and np.all(perm[guided[:, 0]] == guided[:, 1])
    assert len(np.unique(guided[:, 0])) == len(guided)
    # a tiny radius finds nothing when predictions are off by 30 px
    assert len(m.match_guided(query, xy_query + 30, train, xy_train, radius=5.0)) == 0


def test_matching_among_candidates_keeps_to_them():
    """What the epipolar search of triangulation relies on: only allowed pairs, each train to its best allowed query
    (so a look-alike elsewhere in the image neither steals nor vetoes the match), one-to-one."""
    rng = np.random.default_rng(7)
    train = unit_rows(rng, 200)
    query = np.vstack([noisy(rng, train), noisy(rng, train[:100], 0.05)])  # 200+k: a closer look-alike of train k
    iq = np.concatenate([np.arange(200), rng.integers(0, 300, 600)])
    it = np.concatenate([np.arange(200), rng.integers(0, 200, 600)])
    allowed = {(a, b) for a, b in zip(iq, it) if not (a >= 200 and b == a - 200)}
    iq, it = np.array(sorted(allowed)).T
    pairs = NearestNeighbourMatcher().match_candidates(query, train, iq, it)
    assert {tuple(p) for p in pairs} <= allowed
    assert np.sum(pairs[:, 0] == pairs[:, 1]) > 180
    assert len(np.unique(pairs[:, 0])) == len(pairs) == len(np.unique(pairs[:, 1]))
    # the same look-alikes anywhere in the image defeat plain mutual nearest neighbours on the first 100
    plain = NearestNeighbourMatcher().match(query, train)
    assert np.sum((plain[:, 0] == plain[:, 1]) & (plain[:, 0] < 100)) < 20


def test_matcher_hamming_on_binary_descriptors():
    rng = np.random.default_rng(2)
    bits = rng.random((200, 256)) < 0.5
    flipped = bits ^ (rng.random(bits.shape) < 0.05)
    pairs = NearestNeighbourMatcher().match(np.packbits(flipped, axis=1), np.packbits(bits, axis=1))
    assert len(pairs) > 190 and np.all(pairs[:, 0] == pairs[:, 1])


# ---- two-view initialisation ------------------------------------------------------------------------------------
def two_view(X_world, T_world_1, rng, noise=0.5):
    uv0, z0 = project(K, np.eye(4), X_world)
    uv1, z1 = project(K, invert(T_world_1), X_world)
    ok = (z0 > 0) & (z1 > 0) & (uv0 >= 0).all(1) & (uv0 < [640, 480]).all(1) & (uv1 >= 0).all(1) \
        & (uv1 < [640, 480]).all(1)
    return uv0[ok] + rng.normal(0, noise, (ok.sum(), 2)), uv1[ok] + rng.normal(0, noise, (ok.sum(), 2)), X_world[ok]


def test_two_view_selects_essential_for_depth_and_refuses_a_planes_twofold_ambiguity():
    rng = np.random.default_rng(4)
    T = se3_exp(np.array([0.0, 0.08, 0.0, 0.25, 0.0, 0.1]))  # camera 1 in camera 0's frame
    scene = rng.uniform([-3, -1.5, 2], [3, 1.5, 8], (400, 3))
    x0, x1, X = two_view(scene, T, rng)
    rec, reason = reconstruct(K, x0, x1)
    assert rec is not None, reason.reason
    assert rec.model == "essential" and rec.ratio_h < 0.45
    assert np.degrees(rotation_angle(rec.T_0_1[:3, :3].T @ T[:3, :3])) < 0.5
    t_dir = T[:3, 3] / np.linalg.norm(T[:3, 3])
    assert np.degrees(np.arccos(np.clip(rec.T_0_1[:3, 3] @ t_dir, -1, 1))) < 3.0
    # the structure is right up to scale (the reconstruction has a unit baseline)
    scaled = rec.points * np.linalg.norm(T[:3, 3])
    assert len(rec.points) > 300
    assert np.median(np.linalg.norm(scaled - X[rec.match_index], axis=1) / X[rec.match_index, 2]) < 0.05

    # a plane: the homography explains the views, but its decomposition is twofold (translation and plane normal
    # swapped, both in front of both cameras): sideways along a wall or forward over a floor, two views cannot tell
    # which, and the one with more parallax is the wrong one over a floor. Refused, never a wrong motion
    wall = np.column_stack([rng.uniform(-3, 3, 400), rng.uniform(-1.5, 1.5, 400), np.full(400, 4.0)])
    floor = np.column_stack([rng.uniform(-3, 3, 400), np.full(400, 1.0), rng.uniform(1.5, 8, 400)])
    forward = se3_exp(np.array([0.0, 0.02, 0.0, 0.0, 0.0, 0.4]))
    for plane, motion in ((wall, T), (floor, forward)):
        x0, x1, _ = two_view(plane, motion, rng)
        rec, reason = reconstruct(K, x0, x1)
        assert rec is None and reason.reason.startswith("homography: ambiguous"), reason


def forward_pair(rng, forward_m, cam):
    """A robot camera 0.45 m above the floor driving forward towards a wall, as the simulator's sequences do."""
    floor = np.column_stack([rng.uniform(-2, 2, 200), np.full(200, 0.45), rng.uniform(1, 5, 200)])
    wall = np.column_stack([rng.uniform(-2, 2, 200), rng.uniform(-1.5, 0.45, 200), rng.uniform(3, 4, 200)])
    T = se3_exp(np.array([0.0, 0.005, 0.0, 0.0, 0.0, forward_m]))
    X = np.vstack([floor, wall])
    uv0, z0 = project(cam.K, np.eye(4), X)
    uv1, z1 = project(cam.K, invert(T), X)
    size = [cam.width, cam.height]
    ok = (z0 > 0) & (z1 > 0) & (uv0 >= 0).all(1) & (uv0 < size).all(1) & (uv1 >= 0).all(1) & (uv1 < size).all(1)
    idx = rng.permutation(np.flatnonzero(ok))[:120]  # the few keypoints of a 320×240 frame
    return uv0[idx] + rng.normal(0, 0.7, (len(idx), 2)), uv1[idx] + rng.normal(0, 0.7, (len(idx), 2)), T


def test_two_view_forward_motion_initialises_right_or_waits():
    """Forward motion keeps most points near the epipole at low parallax: a median-parallax test then refuses pairs
    the points around them determine well, while too short a baseline lets a sideways motion with a compensating
    rotation (or the floor's homography with translation and normal swapped) fit as well as the true one. Enough
    baseline must initialise, mostly right; too little must wait."""
    cam = D455_IR_640.scaled(0.5)
    right = accepted = 0
    for seed in range(20):
        x0, x1, T = forward_pair(np.random.default_rng(seed), 0.14, cam)
        rec, _ = reconstruct(cam.K, x0, x1)
        if rec is not None:
            accepted += 1
            t_dir = T[:3, 3] / np.linalg.norm(T[:3, 3])
            right += np.degrees(np.arccos(np.clip(rec.T_0_1[:3, 3] @ t_dir, -1, 1))) < 10
    assert accepted >= 16 and right >= 0.7 * accepted
    for seed in range(20):
        rec, reason = reconstruct(cam.K, *forward_pair(np.random.default_rng(seed), 0.04, cam)[:2])
        assert rec is None and ("parallax" in reason.reason or "ambiguous" in reason.reason), reason


def test_two_view_refuses_pure_rotation():
    rng = np.random.default_rng(5)
    T = se3_exp(np.array([0.0, 0.15, 0.0, 0.0, 0.0, 0.0]))
    x0, x1, _ = two_view(rng.uniform([-3, -1.5, 2], [3, 1.5, 8], (400, 3)), T, rng)
    rec, reason = reconstruct(K, x0, x1)
    assert rec is None and any(word in reason.reason for word in ("parallax", "triangulate", "ambiguous"))


# ---- pose refinement --------------------------------------------------------------------------------------------
def test_pnp_and_motion_only_ba_reject_outliers():
    rng = np.random.default_rng(6)
    X = rng.uniform([-2, -1, 2], [2, 1, 6], (600, 3))
    T = se3_exp(np.array([0.05, -0.1, 0.02, 0.1, 0.05, -0.2]))
    uv, _ = project(K, invert(T), X)
    uv += rng.normal(0, 0.5, uv.shape)
    uv[:60] += rng.uniform(15, 60, (60, 2)) * rng.choice([-1, 1], (60, 2))
    T_pnp, inl = pnp_ransac(K, X, uv, 4.0, 100)
    assert T_pnp is not None and inl[60:].mean() > 0.95 and inl[:60].mean() < 0.1
    start = T @ se3_exp(np.array([0.02, 0.02, -0.01, 0.05, -0.03, 0.04]))  # ~2° and ~7 cm off
    T_ref, inl = refine_pose(K, start, X, uv)
    assert np.linalg.norm(T_ref[:3, 3] - T[:3, 3]) < 0.005
    assert np.degrees(rotation_angle(T_ref[:3, :3].T @ T[:3, :3])) < 0.1
    assert not inl[:60].any() and inl[60:].mean() > 0.95
    # wrong matches to points behind the camera must not derail the refinement
    X_bad = np.vstack([X, np.column_stack([rng.uniform(-1, 1, (5, 2)), np.full(5, -2.0)]) + T[:3, 3]])
    uv_bad = np.vstack([uv, rng.uniform(0, 480, (5, 2))])
    T_ref, inl = refine_pose(K, start, X_bad, uv_bad)
    assert np.linalg.norm(T_ref[:3, 3] - T[:3, 3]) < 0.005 and inl[60:600].mean() > 0.95 and not inl[600:].any()


def test_adjoint_moves_a_twist_between_frames():
    T = se3_exp(np.array([0.3, -0.2, 0.5, 1.0, -2.0, 0.5]))
    xi = np.array([0.01, 0.02, -0.03, 0.05, -0.01, 0.02])
    np.testing.assert_allclose(se3_exp(adjoint(T) @ xi), T @ se3_exp(xi) @ invert(T), atol=1e-12)


def test_associate_weighs_the_matches_against_the_prediction_only_where_the_depth_leaves_free():
    """Depth odometry says where the camera is except sideways (a wall ahead); the pose it hands on is 3 cm off
    sideways and 2 cm off forward. With a loose prediction the matches move it back sideways, within the free span,
    and leave forward as the depth said; a tight prediction holds it; with nothing free the pose stays as given."""
    from slam.config import SlamConfig
    from slam.pose_refinement import SubspacePrior
    from slam.tracking import DepthPose, Tracker

    rng = np.random.default_rng(8)
    m, kf, desc, T_true, uv_true, _ = missed_turn(rng, 300)
    inside = np.all((uv_true > 5) & (uv_true < [635, 475]), axis=1)
    features = Features(uv_true[inside].astype(np.float32), np.ones(inside.sum(), np.float32),
                        noisy(rng, desc[inside], 0.1), False, (640, 480))
    T_given = T_true @ se3_exp(np.array([0.0, 0, 0, 0.03, 0, 0.02]))  # in the camera: 3 cm right, 2 cm forward
    sideways = np.array([[0.0, 0, 0, 1, 0, 0]]).T  # a twist of T_cam_world ← exp(δ)·T_cam_world: along camera x
    tracker = Tracker(m, K, SlamConfig(), NearestNeighbourMatcher())
    loose = SubspacePrior(sideways, invert(T_given), 1.0)  # a prediction at the given pose, trusted to 1 m
    est = tracker.associate(features, DepthPose(T_given, loose), kf)
    off = (invert(T_true) @ est.T_world_cam)[:3, 3]
    assert abs(off[0]) < 0.002 and off[2] == pytest.approx(0.02, abs=1e-6)
    assert est.n_inliers > 0.8 * inside.sum()  # the rest lay beyond the search radius of the pose given
    held = tracker.associate(features, DepthPose(T_given, SubspacePrior(np.zeros((6, 0)), invert(T_given), 1.0)), kf)
    np.testing.assert_array_equal(held.T_world_cam, T_given)
    assert held.n_inliers < 0.5 * est.n_inliers  # 3 cm off, most matches fail the χ² gate
    # a prediction trusted to 0.1 mm outweighs ~250 one-pixel matches, each of which sees 3 cm as ~4 px
    tight = tracker.associate(features, DepthPose(T_given, SubspacePrior(sideways, invert(T_given), 1e-4)), kf)
    assert (invert(T_given) @ tight.T_world_cam)[0, 3] == pytest.approx(0.0, abs=0.002)
    # the same prediction halfway to the truth: the estimate stays near the prediction
    halfway = invert(T_true @ se3_exp(np.array([0.0, 0, 0, 0.015, 0, 0.02])))
    near = tracker.associate(features, DepthPose(T_given, SubspacePrior(sideways, halfway, 1e-4)), kf)
    assert (invert(T_true) @ near.T_world_cam)[0, 3] == pytest.approx(0.015, abs=0.002)


# ---- map bookkeeping --------------------------------------------------------------------------------------------
def tiny_features(n, rng):
    return Features(rng.uniform(0, 600, (n, 2)).astype(np.float32), np.ones(n, np.float32), unit_rows(rng, n),
                    False, (640, 480))


def test_map_fusion_and_removal_keep_both_indices_consistent():
    rng = np.random.default_rng(7)
    m = Map(64, False)
    a = m.add_keyframe(0, 0.0, np.eye(4), tiny_features(10, rng))
    b = m.add_keyframe(1, 0.1, np.eye(4), tiny_features(10, rng))
    pa = m.add_points(a, np.arange(5), rng.uniform(1, 2, (5, 3)))
    pb = m.add_points(b, np.arange(5), rng.uniform(1, 2, (5, 3)))
    m.add_observations(b, np.array([7]), pa[:1])  # b also sees a's point 0 at keypoint 7
    ids, counts = m.covisible(a)
    assert list(ids) == [1] and list(counts) == [1]
    m.fuse_points(pb[:2], pa[:2])  # b's points 0,1 are duplicates of a's 0,1
    assert not m.points.alive[pb[:2]].any()
    assert b.point_ids[0] == -1 and b.point_ids[7] == pa[0]  # b kept one observation of the survivor
    assert b.point_ids[1] == pa[1] and m.points.n_obs[pa[1]] == 2 and m.points.n_obs[pa[0]] == 2
    live = m.obs_alive
    for kf_id, p, kp in zip(m.obs_kf[live], m.obs_point[live], m.obs_kp[live]):
        assert m.keyframes[kf_id].point_ids[kp] == p
    m.remove_points(pa[1:2])
    assert a.point_ids[1] == -1 and b.point_ids[1] == -1 and m.points.n_obs[pa[1]] == 0


def test_depth_at_keypoints_validates_and_masks():
    depth = np.zeros((480, 640), np.uint16)
    depth[100, 200], depth[10, 10], depth[20, 20] = 1500, 50, 20000
    z = depth_at_keypoints(depth, np.array([[200.2, 99.8], [10, 10], [20, 20], [300, 300]]), 0.001, 0.1, 8.0)
    assert np.allclose(z, [1.5, 0.0, 0.0, 0.0])
    with pytest.raises(InputError):
        depth_at_keypoints(depth.astype(np.float32), np.zeros((1, 2)), 0.001, 0.1, 8.0)


# ---- vocabulary -------------------------------------------------------------------------------------------------
def clustered_sets(rng, centres, n_sets, per_set):
    sets = []
    for _ in range(n_sets):
        which = rng.integers(0, len(centres), per_set)
        sets.append(noisy(rng, centres[which], 0.3))
    return sets


def test_vocabulary_recovers_clusters_and_round_trips(tmp_path):
    rng = np.random.default_rng(8)
    centres = unit_rows(rng, 16)
    vocab = build_vocabulary(clustered_sets(rng, centres, 30, 100), k=16, seed=0)
    words = vocab.words(centres)
    assert len(np.unique(words)) == 16  # every true cluster its own word
    probe = noisy(rng, centres[[3, 3, 5, 9]], 0.3)
    assert np.array_equal(vocab.words(probe), words[[3, 3, 5, 9]])
    path = tmp_path / "vocab.npz"
    vocab.save(path)
    again = Vocabulary.load(path)
    assert np.array_equal(again.centroids, vocab.centroids) and np.array_equal(again.idf, vocab.idf)
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="sha256"):
        Vocabulary.load(path)
    (tmp_path / "vocab.npz.sha256").unlink()
    with pytest.raises(InputError, match="checksum"):
        Vocabulary.load(path)
    with pytest.raises(InputError, match="expects float"):
        vocab.words(np.zeros((3, 32), np.uint8))


def test_vocabulary_clusters_binary_descriptors_by_hamming():
    rng = np.random.default_rng(12)
    centres = rng.random((8, 256)) < 0.5
    sets = [np.packbits(centres[rng.integers(0, 8, 50)] ^ (rng.random((50, 256)) < 0.05), axis=1)
            for _ in range(20)]
    vocab = build_vocabulary(sets, k=8, seed=0)
    assert vocab.binary and vocab.descriptor_dim == 32
    words = vocab.words(np.packbits(centres, axis=1))
    assert len(np.unique(words)) == 8
    probe = centres[[1, 4]] ^ (rng.random((2, 256)) < 0.05)
    assert np.array_equal(vocab.words(np.packbits(probe, axis=1)), words[[1, 4]])


def test_database_ranks_the_same_place_first():
    rng = np.random.default_rng(9)
    centres = unit_rows(rng, 64)
    vocab = build_vocabulary(clustered_sets(rng, centres, 40, 200), k=64, seed=1)
    # a place shows a handful of words many times; places overlap only by chance
    places = [rng.choice(64, 10, replace=False)[rng.integers(0, 10, 200)] for _ in range(10)]
    db = KeyframeDatabase(vocab)
    for i, p in enumerate(places):
        db.add(i, vocab.bow(noisy(rng, centres[p], 0.3)))
    revisit = vocab.bow(noisy(rng, centres[places[6][:120]], 0.3))  # place 6 again, partly seen
    ids, scores = db.query(revisit)
    assert ids[0] == 6 and scores[0] > 1.5 * scores[1]
    ids, _ = db.query(revisit, exclude=np.array([6]))
    assert 6 not in ids
    assert KeyframeDatabase.score(revisit, revisit) == pytest.approx(1.0, abs=1e-5)


# ---- pose graph -------------------------------------------------------------------------------------------------
def drifted_sq2(similarity_mode, yaw_bias=0.004):
    """SQ2 keyframes with odometry that drifts (a yaw bias in rad per keyframe and, for Sim(3), a scale creep), true
    loops between laps and five false loops with random wrong relative poses between far-apart keyframes."""
    gt = decimate(make_trajectory("sq2", np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5])), 15)
    P, n = gt.poses, len(gt)
    rng = np.random.default_rng(10)
    est, odometry = [P[0]], []
    for i in range(1, n):
        rel = relative(P[i - 1], P[i]) @ se3_exp(np.r_[rng.normal(0, 0.003, 3) + [0, yaw_bias, 0],
                                                       rng.normal(0, 0.005, 3)])
        if similarity_mode:
            rel = rel @ np.diag([1.01, 1.01, 1.01, 1.0])
        est.append(est[-1] @ rel)
        odometry.append(PoseGraphEdge(i - 1, i, rel))
    half = n // 2
    loops = []
    for i in range(2, half - 2, 6):
        j = half + int(np.argmin(np.linalg.norm(P[half:, :3, 3] - P[i, :3, 3], axis=1)))
        loops.append(PoseGraphEdge(i, j, relative(P[i], P[j])))
    false = [PoseGraphEdge(int(rng.integers(0, half - 10)), int(rng.integers(half + 10, n)),
                           se3_exp(np.r_[rng.normal(0, 0.8, 3), rng.normal(0, 1.5, 3)])) for _ in range(5)]
    return gt, np.stack(est), odometry, loops, false


def rigid_part(S):
    out = []
    for s in S:
        R, t, _ = split_similarity(s)
        out.append(similarity(R, t, 1.0))
    return np.stack(out)


@pytest.mark.parametrize("similarity_mode", [False, True])
def test_pose_graph_closes_loops_and_rejects_false_ones(similarity_mode):
    gt, est, odometry, loops, false = drifted_sq2(similarity_mode)
    align = "sim3" if similarity_mode else "se3"

    def err(poses):
        return ate(gt, Trajectory(gt.t, poses), align).stats.rmse

    drift = err(est)
    clean = optimise_pose_graph(est, odometry, loops, similarity_mode)
    robust = optimise_pose_graph(est, odometry, loops + false, similarity_mode)
    assert drift > 0.1
    assert err(rigid_part(clean.S_world_node)) < 0.25 * drift
    assert clean.loop_inliers.all()
    assert robust.loop_inliers[: len(loops)].all() and not robust.loop_inliers[len(loops):].any()
    assert err(rigid_part(robust.S_world_node)) < 1.1 * err(rigid_part(clean.S_world_node)) + 0.005


@pytest.mark.parametrize("similarity_mode", [False, True])
def test_pairwise_consistency_keeps_the_true_loops_gnc_refuses(similarity_mode):
    """Odometry drifting 1.1° a keyframe: by the second lap GNC refuses every true loop, but the true loops agree
    with each other round the short cycles between them and the false ones agree with none; trusted, the true
    set removes most of the drift."""
    gt, est, odometry, loops, false = drifted_sq2(similarity_mode, yaw_bias=0.02)
    align = "sim3" if similarity_mode else "se3"
    drift = ate(gt, Trajectory(gt.t, est), align).stats.rmse
    assert not optimise_pose_graph(est, odometry, loops + false, similarity_mode).loop_inliers.any()
    unit = float(np.median(np.linalg.norm(np.diff(est[:, :3, 3], axis=0), axis=1)))
    measured = [LoopMeasurement(e.i, e.j, e.S_i_j) for e in loops + false]
    adjacency = consistency_graph(measured, est, similarity_mode, unit)
    assert adjacency[: len(loops), : len(loops)].sum() == len(loops) * (len(loops) - 1)
    assert not adjacency[len(loops):].any()
    group = maximum_clique(adjacency, containing=len(loops) - 1)
    assert group == list(range(len(loops)))
    closed = optimise_pose_graph(est, odometry, loops, similarity_mode, trusted_loops=tuple(group))
    assert ate(gt, Trajectory(gt.t, rigid_part(closed.S_world_node)), align).stats.rmse < 0.15 * drift


def test_maximum_clique_equals_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(30):
        n = int(rng.integers(1, 11))
        upper = np.triu(rng.random((n, n)) < rng.uniform(0.2, 0.9), 1)
        adjacency = upper | upper.T
        containing = int(rng.integers(n))
        best = max((s for s in itertools.chain.from_iterable(itertools.combinations(range(n), k)
                                                              for k in range(1, n + 1))
                    if containing in s and all(adjacency[a, b] for a, b in itertools.combinations(s, 2))), key=len)
        group = maximum_clique(adjacency, containing)
        assert len(group) == len(best) and containing in group
        assert all(adjacency[a, b] for a, b in itertools.combinations(group, 2))


def missed_turn(rng, n):
    """A one-keyframe map of n points, and a frame 8° of yaw from where a still motion model predicts it:
    (map, keyframe, point descriptors, T_true, true pixels, predicted pixels)."""
    X = np.c_[rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(3, 6, n)]
    desc = unit_rows(rng, n)
    m = Map(64, False)
    kf = m.add_keyframe(0, 0.0, np.eye(4), Features(project(K, np.eye(4), X)[0].astype(np.float32),
                                                   np.ones(n, np.float32), desc, False, (640, 480)))
    m.add_points(kf, np.arange(n), X)
    T_true = se3_exp(np.r_[0.0, np.radians(8.0), 0.0, 0.02, 0.0, 0.05])
    return m, kf, desc, T_true, project(K, invert(T_true), X)[0], project(K, np.eye(4), X)[0]


def missed_turn_with_lookalikes(rng):
    """missed_turn, and a frame that holds the true keypoints and, scattered within 12 px of each predicted
    position, a look-alike keypoint (descriptor off by 0.5): (map, keyframe, T_true, true-in-image mask, features)."""
    m, kf, desc, T_true, uv_true, uv_pred = missed_turn(rng, 300)
    far = 0.5 * rng.normal(size=desc.shape).astype(np.float32) / np.sqrt(64)
    lookalike = (desc + far) / np.linalg.norm(desc + far, axis=1, keepdims=True)
    inside = np.all((uv_true > 5) & (uv_true < [635, 475]), axis=1)
    keypoints = np.vstack([uv_true[inside], uv_pred + rng.uniform(-12, 12, uv_pred.shape)]).astype(np.float32)
    features = Features(keypoints, np.ones(len(keypoints), np.float32),
                        np.vstack([noisy(rng, desc[inside], 0.1), lookalike]).astype(np.float32), False, (640, 480))
    return m, kf, T_true, inside, features


def test_tracking_falls_back_to_unguided_matches_when_the_guided_ones_disagree():
    """A turn the motion model missed: scattered within the search radius of each predicted position sits a
    look-alike keypoint (descriptor off by 0.5), the true keypoints lie 8° of yaw away. The guided matches are
    plentiful but agree on no pose; the unguided ones find the true keypoints, so the pose is the true one."""
    from slam.config import SlamConfig
    from slam.tracking import Tracker

    rng = np.random.default_rng(4)
    m, kf, T_true, inside, features = missed_turn_with_lookalikes(rng)
    est = Tracker(m, K, SlamConfig(), NearestNeighbourMatcher()).track(features, np.eye(4), kf, 15.0)
    assert est.n_inliers > 0.8 * inside.sum()
    assert np.linalg.norm(est.T_world_cam[:3, 3] - T_true[:3, 3]) < 0.01
    assert np.degrees(rotation_angle(est.T_world_cam[:3, :3].T @ T_true[:3, :3])) < 0.2


def test_tracking_rematches_unguided_when_the_guided_consensus_collapses():
    """A turn the motion model missed, where the guided matches do agree: 25 look-alikes sit exactly where the
    (wrong) prediction puts their points, the true keypoints 8° of yaw away. Their consensus is the prediction,
    with every match an inlier; only the fall from the previous frame's 300 inliers to 25 gives the turn away."""
    from slam.config import SlamConfig
    from slam.tracking import Tracker

    rng = np.random.default_rng(5)
    m, kf, desc, T_true, uv_true, uv_pred = missed_turn(rng, 300)
    inside = np.flatnonzero(np.all((uv_true > 5) & (uv_true < [635, 475]), axis=1))
    decoys = rng.choice(len(uv_pred), 25, replace=False)
    keypoints = np.vstack([uv_true[inside], uv_pred[decoys]]).astype(np.float32)
    descriptors = np.vstack([noisy(rng, desc[inside], 0.1), noisy(rng, desc[decoys], 0.4)]).astype(np.float32)
    features = Features(keypoints, np.ones(len(keypoints), np.float32), descriptors, False, (640, 480))
    tracker = Tracker(m, K, SlamConfig(), NearestNeighbourMatcher())

    held = tracker.track(features, np.eye(4), kf, 15.0)  # nothing to compare with: the prediction stands
    assert np.linalg.norm(held.T_world_cam[:3, 3]) < 0.01 and held.n_inliers <= 25
    est = tracker.track(features, np.eye(4), kf, 15.0, previous_inliers=300)
    assert est.n_inliers > 0.8 * len(inside)
    assert np.linalg.norm(est.T_world_cam[:3, 3] - T_true[:3, 3]) < 0.01
    assert np.degrees(rotation_angle(est.T_world_cam[:3, :3].T @ T_true[:3, :3])) < 0.2


def test_tracker_latency_counts_each_stage_where_it_ran(monkeypatch):
    """The unguided re-match runs between two PnPs; its cost is `match`, not `pnp` (an unguided match slowed by
    40 ms shows up in `match`, and `pnp` stays the PnP calls alone)."""
    import time as time_module

    import slam.tracking as tracking
    from slam.config import SlamConfig

    rng = np.random.default_rng(4)
    m, kf, T_true, inside, features = missed_turn_with_lookalikes(rng)
    real_unguided = tracking.Tracker._match_unguided
    calls = []

    def slow_unguided(self, *args, **kwargs):
        calls.append(1)
        time_module.sleep(0.04)
        return real_unguided(self, *args, **kwargs)

    monkeypatch.setattr(tracking.Tracker, "_match_unguided", slow_unguided)
    est = tracking.Tracker(m, K, SlamConfig(), NearestNeighbourMatcher()).track(features, np.eye(4), kf, 15.0)
    assert len(calls) == 1  # the guided matches agreed on no pose: one unguided re-match
    assert est.latency_ms["match"] >= 40.0
    assert est.latency_ms["pnp"] < 20.0
    assert set(est.latency_ms) == {"local_map", "match", "pnp", "refine", "search_local_map"}


def test_which_points_are_visible_does_not_depend_on_the_monocular_maps_unit():
    """A monocular map's unit is arbitrary and drifts: the same view at 1/1000 of the scale sees the same points
    (a near limit in map units once hid every point of a map that had shrunk below it)."""
    from slam.local_mapping import visible_mask

    cam = D455_IR_640.scaled(0.5)
    rng = np.random.default_rng(0)
    X = rng.uniform([-2, -1.5, 1], [2, 1.5, 4], (300, 3))
    normal = X / np.linalg.norm(X, axis=1, keepdims=True)  # the mean viewing direction
    T = se3_exp(np.array([0.0, 0.1, 0.0, 0.2, 0.0, -0.3]))
    ok, _ = visible_mask(cam.K, (cam.width, cam.height), T, X, normal, 60.0)
    T_small = T.copy()
    T_small[:3, 3] *= 1e-3
    ok_small, _ = visible_mask(cam.K, (cam.width, cam.height), T_small, X * 1e-3, normal, 60.0)
    assert 50 < ok.sum() < len(X) and np.array_equal(ok, ok_small)
