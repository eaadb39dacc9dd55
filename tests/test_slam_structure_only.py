import gtsam
import numpy as np

from datasets.camera import D455_IR_640
from frontend.features import Features
from slam.bundle_adjustment import BundleOptions, bundle_adjust
from slam.geometry import invert, project
from slam.map import Map
from slam.structure_only import CHI2_2D, CHI2_3D, refine_points

K = D455_IR_640.K
BASELINE = 0.095


def scene(rng, n_points=150, n_cams=5):
    """Cameras along x looking down +z at points 2-4 m away; every camera sees every point, some pixels are outliers,
    half the observations carry a noisy depth."""
    X = np.column_stack([rng.uniform(-1, 1, n_points), rng.uniform(-0.7, 0.7, n_points), rng.uniform(2, 4, n_points)])
    poses = []
    for i in range(n_cams):
        T = np.eye(4)
        T[0, 3] = 0.1 * i
        poses.append(T)
    obs_cam, obs_pt, uv, depth = [], [], [], []
    for c, T in enumerate(poses):
        p, z = project(K, invert(T), X)
        pix = p + rng.normal(0, 1.0, p.shape)
        outlier = rng.random(n_points) < 0.1
        pix[outlier] += rng.normal(0, 25, (outlier.sum(), 2))
        d = np.where(rng.random(n_points) < 0.5, z + rng.normal(0, 0.01, n_points), 0.0)
        obs_cam += [c] * n_points
        obs_pt += list(range(n_points))
        uv.append(pix)
        depth.append(d)
    return X, np.stack(poses), np.array(obs_cam), np.array(obs_pt), np.concatenate(uv), np.concatenate(depth)


def gtsam_points(poses, obs_cam, obs_pt, uv, depth, X0, iterations):
    """The same problem in GTSAM: poses pinned by tight priors, Huber projection and stereo factors."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for c, T in enumerate(poses):
        values.insert(c, gtsam.Pose3(T))
        graph.add(gtsam.PriorFactorPose3(c, gtsam.Pose3(T), gtsam.noiseModel.Isotropic.Sigma(6, 1e-8)))
    mono = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(np.sqrt(CHI2_2D)),
                                          gtsam.noiseModel.Isotropic.Sigma(2, 1.0))
    stereo = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(np.sqrt(CHI2_3D)),
                                            gtsam.noiseModel.Isotropic.Sigma(3, 1.0))
    cal = gtsam.Cal3_S2(K[0, 0], K[1, 1], 0.0, K[0, 2], K[1, 2])
    scal = gtsam.Cal3_S2Stereo(K[0, 0], K[1, 1], 0.0, K[0, 2], K[1, 2], BASELINE)
    bf = K[0, 0] * BASELINE
    key = lambda p: int(p) + 1000  # noqa: E731
    for c, p, (u, v), d in zip(obs_cam, obs_pt, uv, depth):
        if d > 0:
            graph.add(gtsam.GenericStereoFactor3D(gtsam.StereoPoint2(u, u - bf / d, v), stereo, int(c), key(p), scal))
        else:
            graph.add(gtsam.GenericProjectionFactorCal3_S2(gtsam.Point2(u, v), mono, int(c), key(p), cal))
    for p, x in enumerate(X0):
        values.insert(key(p), gtsam.Point3(x))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(iterations)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return np.stack([result.atPoint3(key(p)) for p in range(len(X0))])


def robust_cost(points, poses, obs_cam, obs_pt, uv, depth, bf):
    """Per point: the Huber cost GTSAM's factors give (projection, and the virtual right camera with depth)."""
    cost = np.zeros(len(points))
    for c, T in enumerate(poses):
        rows = np.flatnonzero(obs_cam == c)
        p, z = project(K, invert(T), points[obs_pt[rows]])
        e2 = np.sum((p - uv[rows]) ** 2, 1)
        d = depth[rows]
        stereo = (d > 0) & (bf is not None)
        if bf is not None:
            e2 += np.where(stereo, ((p[:, 0] - bf / z) - (uv[rows, 0] - bf / np.where(stereo, d, 1))) ** 2, 0)
        k2 = np.where(stereo, CHI2_3D, CHI2_2D)
        e = np.sqrt(e2)
        np.add.at(cost, obs_pt[rows], np.where(e2 <= k2, 0.5 * e2, np.sqrt(k2) * e - 0.5 * k2))
    return cost


def agrees_with_gtsam(ours, reference, cost_ours, cost_reference):
    """Nearly every point at GTSAM's optimum; where a robust cost has several minima, one at least as low."""
    same = np.linalg.norm(ours - reference, axis=1) < 1e-3
    return same.mean() > 0.9 and np.all(cost_ours[~same] <= cost_reference[~same] * (1 + 1e-5))


def test_refined_points_reach_gtsams_optimum():
    rng = np.random.default_rng(0)
    X, poses, obs_cam, obs_pt, uv, depth = scene(rng)
    X0 = X + rng.normal(0, 0.2, X.shape)
    ours = refine_points(poses[obs_cam], obs_pt, X0, uv, depth, K, 1.0, BASELINE, iterations=30)[0]
    reference = gtsam_points(poses, obs_cam, obs_pt, uv, depth, X0, iterations=100)
    bf = K[0, 0] * BASELINE
    assert agrees_with_gtsam(ours, reference, robust_cost(ours, poses, obs_cam, obs_pt, uv, depth, bf),
                             robust_cost(reference, poses, obs_cam, obs_pt, uv, depth, bf))
    assert np.median(np.linalg.norm(ours - X, axis=1)) < 0.5 * np.median(np.linalg.norm(X0 - X, axis=1))


def test_refined_points_without_depth_use_projections_only():
    rng = np.random.default_rng(1)
    X, poses, obs_cam, obs_pt, uv, depth = scene(rng)
    depth[:] = 0
    X0 = X + rng.normal(0, 0.2, X.shape)
    ours = refine_points(poses[obs_cam], obs_pt, X0, uv, depth, K, 1.0, None, iterations=30)[0]
    reference = gtsam_points(poses, obs_cam, obs_pt, uv, depth, X0, iterations=100)
    assert agrees_with_gtsam(ours, reference, robust_cost(ours, poses, obs_cam, obs_pt, uv, depth, None),
                             robust_cost(reference, poses, obs_cam, obs_pt, uv, depth, None))


def test_local_bundle_adjustment_with_every_pose_held_moves_only_points():
    """A window of depth-posed keyframes: the poses stay bit for bit, the points move toward the truth and the
    gross outliers come back as outlier rows."""
    rng = np.random.default_rng(2)
    X, poses, obs_cam, obs_pt, uv, depth = scene(rng, n_points=80, n_cams=3)
    n = len(X)
    m = Map(32, True)
    for c, T in enumerate(poses):
        rows = obs_cam == c
        f = Features(uv[rows].astype(np.float32), np.ones(n, np.float32), np.zeros((n, 32), np.uint8), True,
                     (640, 480))
        m.add_keyframe(c, float(c), T, f, depth[rows], pose_from_depth=True)
    X0 = X + rng.normal(0, 0.2, X.shape)
    ids = m.add_points(m.keyframes[0], np.arange(n), X0)
    for c in (1, 2):
        m.add_observations(m.keyframes[c], np.arange(n), ids)
    before = [kf.T_world_cam.copy() for kf in m.keyframes]
    result = bundle_adjust(m, K, np.array([1, 2]), np.array([0]), np.flatnonzero(m.obs_alive),
                           BundleOptions(1.0, 10, BASELINE))
    assert all(np.array_equal(kf.T_world_cam, T) for kf, T in zip(m.keyframes, before))
    err = np.linalg.norm(m.points.position[ids] - X, axis=1)
    assert np.median(err) < 0.5 * np.median(np.linalg.norm(X0 - X, axis=1))
    assert result.error_after < result.error_before
    true_uv = np.concatenate([project(K, invert(T), X)[0] for T in poses])
    gross = np.flatnonzero(np.linalg.norm(uv - true_uv, axis=1) > 20)
    assert len(gross) and np.isin(gross, result.outlier_rows).mean() > 0.9
