"""Structure-only bundle adjustment: map points refined against keyframes whose poses stay where they are.

In RGB-D mode depth odometry poses nearly every keyframe and bundle adjustment holds those poses
(slam/bundle_adjustment.py), so a local window often has no pose left to move. The problem then splits into one
independent 3-parameter least-squares problem per point, which a batched Levenberg-Marquardt solves for every point
at once in numpy: the same cost GTSAM minimises there (projection or virtual-stereo residuals, Huber at the χ² gate),
without building a factor graph of thousands of factors for it (175 ms a keyframe at 30 Hz, half of mapping).
"""
from __future__ import annotations

import numpy as np

from slam.geometry import invert

CHI2_2D, CHI2_3D = 5.991, 7.815


def _residuals(R_cw: np.ndarray, t_cw: np.ndarray, X: np.ndarray, uv: np.ndarray, depth: np.ndarray,
               K: np.ndarray, bf: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Per observation: residual (N×3; the third row is the virtual right camera's u, 0 without depth) and its
    Jacobian with respect to the world point (N×3×3)."""
    Xc = np.einsum("nij,nj->ni", R_cw, X) + t_cw
    z = np.where(Xc[:, 2] > 1e-6, Xc[:, 2], 1e-6)
    fx, fy = K[0, 0], K[1, 1]
    u = fx * Xc[:, 0] / z + K[0, 2]
    v = fy * Xc[:, 1] / z + K[1, 2]
    r = np.zeros((len(X), 3))
    r[:, 0], r[:, 1] = u - uv[:, 0], v - uv[:, 1]
    J_c = np.zeros((len(X), 3, 3))  # d(u, v, u_R) / d(camera point)
    J_c[:, 0, 0] = fx / z
    J_c[:, 0, 2] = -fx * Xc[:, 0] / z**2
    J_c[:, 1, 1] = fy / z
    J_c[:, 1, 2] = -fy * Xc[:, 1] / z**2
    stereo = depth > 0
    if bf is not None and stereo.any():
        # u_R = u − f·b/z (ORB-SLAM's RGB-D formulation, Mur-Artal & Tardós 2017)
        r[stereo, 2] = (u[stereo] - bf / z[stereo]) - (uv[stereo, 0] - bf / depth[stereo])
        J_c[stereo, 2] = J_c[stereo, 0]
        J_c[stereo, 2, 2] += bf / z[stereo] ** 2
    return r, J_c @ R_cw


def _huber(e2: np.ndarray, gate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Huber cost and IRLS weight of whitened squared errors, with the threshold at √gate (GTSAM's Huber)."""
    e, k = np.sqrt(e2), np.sqrt(gate)
    inside = e <= k
    cost = np.where(inside, 0.5 * e2, k * e - 0.5 * gate)
    return cost, np.where(inside, 1.0, k / np.maximum(e, 1e-12))


def _sum_per_point(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """n×... sums of `values` (N×...) grouped by `index`, by bincount per component (np.add.at is 10× slower)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(index, flat[:, j], minlength=n) for j in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + values.shape[1:])


def refine_points(T_world_cam: np.ndarray, point_of_obs: np.ndarray, X: np.ndarray, uv: np.ndarray,
                  depth: np.ndarray, K: np.ndarray, sigma: float, stereo_baseline: float | None,
                  iterations: int) -> tuple[np.ndarray, float, float]:
    """P×3 refined points from their observations (one camera pose T_world_cam[i], point index point_of_obs[i],
    pixel uv[i] and depth[i], 0: none), minimising the Huber-robust reprojection error by `iterations` damped
    Gauss-Newton steps per point, each kept only where it lowers that point's cost; with the total cost before and
    after."""
    T_cw = invert(T_world_cam)
    R_cw, t_cw = T_cw[:, :3, :3], T_cw[:, :3, 3]
    bf = K[0, 0] * stereo_baseline if stereo_baseline is not None else None
    gate = np.where((depth > 0) & (bf is not None), CHI2_3D, CHI2_2D)
    n = len(X)
    X = X.copy()
    lam = np.full(n, 1e-3)

    def linearised(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per point cost; per observation the weighted normal-equation terms JᵀWJ and JᵀWr."""
        r, J = _residuals(R_cw, t_cw, points[point_of_obs], uv, depth, K, bf)
        cost, w = _huber(np.sum(r**2, 1) / sigma**2, gate)
        Jw = J * (w / sigma**2)[:, None, None]
        return (np.bincount(point_of_obs, cost, minlength=n), np.einsum("nki,nkj->nij", Jw, J),
                np.einsum("nki,nk->ni", Jw, r))

    cost, JtJ, Jtr = linearised(X)
    cost_before = float(cost.sum())
    for _ in range(iterations):
        H, g = _sum_per_point(point_of_obs, JtJ, n), _sum_per_point(point_of_obs, Jtr, n)
        diag = np.einsum("nii->ni", H)
        damped = H + (lam[:, None] * np.maximum(diag, 1e-9))[:, :, None] * np.eye(3)
        trial = X - np.linalg.solve(damped, g[:, :, None])[:, :, 0]
        trial_cost, trial_JtJ, trial_Jtr = linearised(trial)
        better = trial_cost < cost
        X[better], cost[better] = trial[better], trial_cost[better]
        obs_better = better[point_of_obs]
        JtJ[obs_better], Jtr[obs_better] = trial_JtJ[obs_better], trial_Jtr[obs_better]
        lam = np.where(better, lam * 0.1, lam * 10.0)
    return X, cost_before, float(cost.sum())
