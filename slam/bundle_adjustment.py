"""Bundle adjustment of keyframes and map points in GTSAM, bounded by a keyframe window and an iteration budget.

Projection factors (GenericProjectionFactorCal3_S2) with a Huber kernel at √5.991 (95% χ², 2 dof) as in ORB-SLAM's
local BA; in RGB-D mode observations with depth become stereo factors on a virtual right camera (u_R = u − f·b/z,
ORB-SLAM's RGB-D formulation, Mur-Artal & Tardós 2017), which keeps the map metric. Keyframes outside the window that
see the window's points are held fixed and anchor the gauge.
"""
from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from slam.geometry import invert
from slam.map import Map
from slam.structure_only import CHI2_2D, CHI2_3D, refine_points

POINT_KEY_OFFSET = 1 << 32  # integer keys (< 2^53) survive gtsam.utilities' float key vectors


@dataclass(frozen=True)
class BundleOptions:
    sigma: float = 1.0
    iterations: int = 5
    stereo_baseline: float | None = None  # metres; None: monocular factors only


@dataclass
class BundleResult:
    n_keyframes: int
    n_points: int
    n_observations: int
    error_before: float
    error_after: float
    outlier_rows: np.ndarray


def _gather(map_: Map, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels and depths (0: none) of observation rows."""
    kfs, kps = map_.obs_kf[rows], map_.obs_kp[rows]
    uv, depth = np.zeros((len(rows), 2)), np.zeros(len(rows))
    for k in np.unique(kfs):
        m = kfs == k
        kf = map_.keyframes[k]
        uv[m] = kf.features.keypoints[kps[m]]
        if kf.depth is not None:
            depth[m] = kf.depth[kps[m]]
    return uv, depth


def _poses_of(map_: Map, kfs: np.ndarray) -> np.ndarray:
    """T_world_cam of each of `kfs` (N×4×4), stacked once per distinct keyframe."""
    ids, index = np.unique(kfs, return_inverse=True)
    return np.stack([map_.keyframes[k].T_world_cam for k in ids])[index]


def _chi2(map_: Map, K: np.ndarray, rows: np.ndarray, uv: np.ndarray, depth: np.ndarray, options: BundleOptions,
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-row whitened squared error, its χ² gate (2 or 3 dof) and the point depth in the observing camera."""
    kfs = map_.obs_kf[rows]
    T_cw = invert(_poses_of(map_, kfs))
    X = map_.points.position[map_.obs_point[rows]]
    Xc = np.einsum("nij,nj->ni", T_cw[:, :3, :3], X) + T_cw[:, :3, 3]
    z = Xc[:, 2]
    safe = np.where(z > 1e-6, z, 1e-6)
    u = K[0, 0] * Xc[:, 0] / safe + K[0, 2]
    v = K[1, 1] * Xc[:, 1] / safe + K[1, 2]
    chi2 = ((u - uv[:, 0]) ** 2 + (v - uv[:, 1]) ** 2) / options.sigma**2
    gate = np.full(len(rows), CHI2_2D)
    if options.stereo_baseline is not None:
        stereo = depth > 0
        bf = K[0, 0] * options.stereo_baseline
        ur_pred = u - bf / safe
        ur_meas = uv[:, 0] - bf / np.where(stereo, depth, 1.0)
        chi2 = chi2 + np.where(stereo, (ur_pred - ur_meas) ** 2 / options.sigma**2, 0.0)
        gate = np.where(stereo, CHI2_3D, CHI2_2D)
    return chi2, gate, z


@dataclass
class BundleProblem:
    """The observation rows a bundle adjustment uses (each point seen twice, or once with depth), with their pixels,
    depths (0: none), points and keyframes; `window` the free poses, `fixed` the held ones."""

    window: np.ndarray
    fixed: np.ndarray
    rows: np.ndarray
    uv: np.ndarray
    depth: np.ndarray
    pts: np.ndarray
    kfs: np.ndarray

    def subset(self, keep: np.ndarray, window: np.ndarray) -> BundleProblem:
        """The rows `keep` (mask or indices) with `window` free and every other keyframe they touch held."""
        kfs = self.kfs[keep]
        return BundleProblem(window, np.setdiff1d(np.unique(kfs), window), self.rows[keep], self.uv[keep],
                             self.depth[keep], self.pts[keep], kfs)


def prepare(map_: Map, window: np.ndarray, fixed: np.ndarray, rows: np.ndarray,
            options: BundleOptions) -> BundleProblem:
    """Split the window into free and held poses and keep the rows whose points are determined."""
    window, fixed = np.asarray(window, np.int64), np.asarray(fixed, np.int64)
    # a pose measured by depth odometry stays: on dark denoised frames the features' reprojection errors pulled
    # ICP-accurate poses off (CLEAR-IR RGB-D SQ1 ELL 0.10 m with them held, 0.51 m with them free)
    held = np.array([k for k in window if map_.keyframes[k].pose_from_depth], np.int64)
    window, fixed = np.setdiff1d(window, held), np.union1d(fixed, held)
    uv, depth = _gather(map_, rows)
    if options.stereo_baseline is None:
        depth[:] = 0
    pts = map_.obs_point[rows]
    # a point needs two views, or one with depth, to be determined
    support = np.bincount(pts, weights=1.0 + (depth > 0), minlength=len(map_.points))
    use = support[pts] >= 2
    rows = rows[use]
    return BundleProblem(window, fixed, rows, uv[use], depth[use], pts[use], map_.obs_kf[rows])


def bundle_adjust(map_: Map, K: np.ndarray, window: np.ndarray, fixed: np.ndarray, rows: np.ndarray,
                  options: BundleOptions) -> BundleResult:
    """Optimise the poses of `window` keyframes and the points observed in `rows` (observation-table rows whose
    keyframes are in window ∪ fixed); write the result back into the map and return the rows that stay outliers."""
    problem = prepare(map_, window, fixed, rows, options)
    if len(problem.window) == 0:  # every pose held (RGB-D, posed by depth): one small problem per point
        return solve_structure(map_, K, problem, options)
    return solve_jointly(map_, K, problem, options)


def _empty(n_keyframes: int) -> BundleResult:
    return BundleResult(n_keyframes, 0, 0, 0.0, 0.0, np.zeros(0, np.int64))


def solve_jointly(map_: Map, K: np.ndarray, problem: BundleProblem, options: BundleOptions) -> BundleResult:
    """The free poses and every point of `problem` in one GTSAM graph, solved by Levenberg-Marquardt."""
    window, fixed, rows, uv, depth, pts, kfs = (problem.window, problem.fixed, problem.rows, problem.uv,
                                                problem.depth, problem.pts, problem.kfs)
    if len(rows) == 0:
        return _empty(len(window))
    huber = gtsam.noiseModel.mEstimator.Huber.Create(np.sqrt(CHI2_2D))
    mono_noise = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Isotropic.Sigma(2, options.sigma))
    stereo_noise = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(np.sqrt(CHI2_3D)), gtsam.noiseModel.Isotropic.Sigma(3, options.sigma))
    cal = gtsam.Cal3_S2(K[0, 0], K[1, 1], 0.0, K[0, 2], K[1, 2])
    fixed_noise = gtsam.noiseModel.Isotropic.Sigma(6, 1e-4)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for k in np.unique(np.concatenate([window, fixed])):
        pose = gtsam.Pose3(map_.keyframes[k].T_world_cam)
        values.insert(int(k), pose)
        if k not in window:  # a tight prior, not NonlinearEquality: 3× faster to solve, and moves < 0.1 mm
            graph.add(gtsam.PriorFactorPose3(int(k), pose, fixed_noise))
    mono = depth <= 0
    for k in np.unique(kfs[mono]):
        m = mono & (kfs == k)
        keys = (pts[m] + POINT_KEY_OFFSET).astype(np.float64).reshape(-1, 1)
        gtsam.utilities.insertProjectionFactors(graph, int(k), keys, np.ascontiguousarray(uv[m].T), mono_noise, cal)
    if options.stereo_baseline is not None:
        stereo_cal = gtsam.Cal3_S2Stereo(K[0, 0], K[1, 1], 0.0, K[0, 2], K[1, 2], options.stereo_baseline)
        bf = K[0, 0] * options.stereo_baseline
        for i in np.flatnonzero(~mono):
            meas = gtsam.StereoPoint2(uv[i, 0], uv[i, 0] - bf / depth[i], uv[i, 1])
            graph.add(gtsam.GenericStereoFactor3D(meas, stereo_noise, int(kfs[i]), int(pts[i] + POINT_KEY_OFFSET),
                                                  stereo_cal))
    point_ids = np.unique(pts)
    for p, X in zip(point_ids, map_.points.position[point_ids]):
        values.insert(int(p + POINT_KEY_OFFSET), gtsam.Point3(X))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(options.iterations)
    params.setLinearSolverType("MULTIFRONTAL_CHOLESKY")
    error_before = graph.error(values)
    try:
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    except RuntimeError:  # an indeterminate system: keep the map as it is
        return _empty(len(window))
    for k in window:
        map_.keyframes[k].T_world_cam = result.atPose3(int(k)).matrix()
    map_.points.position[point_ids] = gtsam.utilities.extractPoint3(result)
    map_.version += 1
    chi2, gate, z = _chi2(map_, K, rows, uv, depth, options)
    outliers = rows[(chi2 > gate) | (z <= 0)]
    return BundleResult(len(window), len(point_ids), len(rows), error_before, graph.error(result), outliers)


def solve_structure(map_: Map, K: np.ndarray, problem: BundleProblem, options: BundleOptions) -> BundleResult:
    """The problem's points refined with every keyframe pose held (slam/structure_only.py)."""
    rows, uv, depth, pts, kfs = problem.rows, problem.uv, problem.depth, problem.pts, problem.kfs
    if len(rows) == 0:
        return _empty(0)
    point_ids, point_of_obs = np.unique(pts, return_inverse=True)
    T_world_cam = _poses_of(map_, kfs)
    map_.points.position[point_ids], cost_before, cost_after = refine_points(
        T_world_cam, point_of_obs, map_.points.position[point_ids], uv, depth, K, options.sigma,
        options.stereo_baseline, options.iterations)
    map_.version += 1
    chi2, gate, z = _chi2(map_, K, rows, uv, depth, options)
    outliers = rows[(chi2 > gate) | (z <= 0)]
    return BundleResult(0, len(point_ids), len(rows), cost_before, cost_after, outliers)
