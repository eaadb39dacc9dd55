import copy

import numpy as np

import slam.global_bundle as global_bundle
from datasets.camera import D455_IR_640
from frontend.features import Features
from slam.bundle_adjustment import BundleOptions, bundle_adjust, prepare
from slam.geometry import invert, project
from slam.global_bundle import free_components, global_bundle_adjust
from slam.map import Map

K = D455_IR_640.K
BASELINE = 0.095
N_KF, PER_TRIPLET = 9, 25
FREE = (2, 7)  # not depth-posed: two free keyframes that share no point (their triplets do not overlap)


def looped_map(rng):
    """Keyframes along x looking down +z; each run of three consecutive keyframes shares its own points. Keyframes
    in FREE have perturbed poses and are free; the others are depth-posed (held), keyframe 0 fixed."""
    poses = []
    for i in range(N_KF):
        T = np.eye(4)
        T[0, 3] = 0.25 * i
        poses.append(T)
    seen_by, X = [], []
    for first in range(N_KF - 2):
        X.append(np.column_stack([rng.uniform(-0.6, 0.6, PER_TRIPLET) + 0.25 * (first + 1),
                                  rng.uniform(-0.5, 0.5, PER_TRIPLET), rng.uniform(1, 2, PER_TRIPLET)]))
        seen_by += [(first, first + 1, first + 2)] * PER_TRIPLET
    X = np.concatenate(X)
    m = Map(32, True)
    kps = []
    for k, T in enumerate(poses):
        mine = np.array([p for p, s in enumerate(seen_by) if k in s])
        uv, z = project(K, invert(T), X[mine])
        uv = uv + rng.normal(0, 1.0, uv.shape)
        outlier = rng.random(len(mine)) < 0.05
        uv[outlier] += rng.normal(0, 25, (outlier.sum(), 2))
        depth = np.where(rng.random(len(mine)) < 0.5, z + rng.normal(0, 0.01, len(mine)), 0.0)
        T_est = T.copy()
        if k in FREE:
            T_est[:3, 3] += rng.normal(0, 0.02, 3)
        f = Features(uv.astype(np.float32), np.ones(len(mine), np.float32), np.zeros((len(mine), 32), np.uint8),
                     True, (640, 480))
        m.add_keyframe(k, float(k), T_est, f, depth, pose_from_depth=k not in FREE)
        kps.append(mine)
    ids = m.points.add(X + rng.normal(0, 0.05, X.shape), np.zeros((len(X), 32), np.uint8), np.zeros((len(X), 3)), 0)
    for k, mine in enumerate(kps):
        m.add_observations(m.keyframes[k], np.arange(len(mine)), ids[mine])
    return m, np.stack(poses), X


def run(m, solver, **kw):
    m = copy.deepcopy(m)
    kfs = np.arange(N_KF)
    result = solver(m, K, kfs[1:], kfs[:1], np.flatnonzero(m.obs_alive), BundleOptions(1.0, 10, BASELINE), **kw)
    return m, result


def test_components_split_the_free_keyframes_and_leave_held_only_points_out():
    m, _, _ = looped_map(np.random.default_rng(0))
    kfs = np.arange(N_KF)
    problem = prepare(m, kfs[1:], kfs[:1], np.flatnonzero(m.obs_alive), BundleOptions(1.0, 10, BASELINE))
    assert list(problem.window) == list(FREE)
    label, row_label = free_components(problem)
    assert label[0] != label[1]
    # a point belongs to a free keyframe's component exactly when that keyframe sees it
    for free, lab in zip(FREE, label):
        seen = np.unique(problem.pts[problem.kfs == free])
        assert set(np.unique(problem.pts[row_label == lab])) == set(seen)
    held_only = np.unique(problem.pts[row_label < 0])
    assert len(held_only) and not np.isin(held_only, problem.pts[np.isin(problem.kfs, FREE)]).any()


def test_pieces_give_the_single_graphs_result_on_a_small_map():
    """Against bundle_adjust's one GTSAM graph: the free poses and the points agree to well under the noise, the held
    poses stay, and the outlier rows are the same."""
    m, _, X = looped_map(np.random.default_rng(1))
    whole, r_whole = run(m, bundle_adjust)
    pieces, r_pieces = run(m, global_bundle_adjust, chunk_points=30)
    for k in range(N_KF):
        a, b = whole.keyframes[k].T_world_cam, pieces.keyframes[k].T_world_cam
        assert np.abs(a - b).max() < 1e-4
        if k not in FREE:
            assert np.array_equal(b, m.keyframes[k].T_world_cam)
        else:  # optimised, not held
            assert np.abs(b - m.keyframes[k].T_world_cam).max() > 1e-3
    diff = np.linalg.norm(whole.points.position - pieces.points.position, axis=1)
    error = np.linalg.norm(pieces.points.position - X, axis=1)
    assert np.median(error) < 0.3 * np.median(np.linalg.norm(m.points.position - X, axis=1))
    assert np.median(diff) < 0.02 * np.median(error) and diff.max() < np.median(error)
    assert abs(r_pieces.error_after - r_whole.error_after) < 1e-3 * r_whole.error_after
    assert np.array_equal(np.sort(r_pieces.outlier_rows), np.sort(r_whole.outlier_rows))
    assert r_pieces.error_after < r_pieces.error_before
    assert (r_pieces.n_points, r_pieces.n_observations) == (r_whole.n_points, r_whole.n_observations)
    assert np.median(np.linalg.norm(pieces.points.position - X, axis=1)) < 0.5 * np.median(
        np.linalg.norm(m.points.position - X, axis=1))


def test_every_piece_is_bounded_by_the_chunk(monkeypatch):
    """The memory bound: no GTSAM graph larger than its component, no structure-only chunk over `chunk_points`;
    and a point refined in chunks lands where it does in one batch (its problem is its own)."""
    m, _, _ = looped_map(np.random.default_rng(2))
    sizes = {"joint": [], "structure": []}
    for name, kind in (("solve_jointly", "joint"), ("solve_structure", "structure")):
        real = getattr(global_bundle, name)

        def spy(map_, K_, problem, options, real=real, kind=kind):
            sizes[kind].append(len(np.unique(problem.pts)))
            return real(map_, K_, problem, options)

        monkeypatch.setattr(global_bundle, name, spy)
    small, _ = run(m, global_bundle_adjust, chunk_points=10)
    per_free = [len(np.unique(m.obs_point[m.obs_kf == k])) for k in FREE]
    assert len(sizes["joint"]) == 2 and max(sizes["joint"]) <= max(per_free)
    assert len(sizes["structure"]) > 1 and max(sizes["structure"]) <= 10
    monkeypatch.undo()
    large, _ = run(m, global_bundle_adjust, chunk_points=10**6)
    held_only = np.setdiff1d(np.arange(len(m.points)), m.obs_point[np.isin(m.obs_kf, FREE)])
    assert np.allclose(small.points.position[held_only], large.points.position[held_only], rtol=0, atol=1e-9)


def test_a_map_without_free_poses_is_refined_in_chunks_as_in_one_batch():
    """Every keyframe depth-posed: no GTSAM graph at all, and the chunked points land where one batch puts them."""
    m, _, _ = looped_map(np.random.default_rng(3))
    for kf in m.keyframes:
        kf.pose_from_depth = True
    whole, r_whole = run(m, bundle_adjust)
    pieces, r_pieces = run(m, global_bundle_adjust, chunk_points=7)
    assert r_pieces.n_keyframes == 0 and r_pieces.n_points == r_whole.n_points
    assert np.allclose(pieces.points.position, whole.points.position, rtol=0, atol=1e-9)
    assert np.array_equal(np.sort(r_pieces.outlier_rows), np.sort(r_whole.outlier_rows))
