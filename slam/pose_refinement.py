"""Camera pose from 2-D–3-D matches: PnP RANSAC for a robust start, motion-only bundle adjustment to refine it.

The refinement is ORB-SLAM's PoseOptimization (Mur-Artal et al. 2015, Sec. V-B), written as vectorised Gauss–Newton:
Huber-weighted reprojection errors, four rounds with outliers re-classified by χ² (2 dof, 95%) between rounds.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from slam.geometry import invert, se3_exp, se3_log

CHI2_2D = 5.991  # 95 % χ², 2 dof


def pnp_ransac(K: np.ndarray, X_world: np.ndarray, uv: np.ndarray, reprojection_px: float, iterations: int,
               confidence: float = 0.99) -> tuple[np.ndarray | None, np.ndarray]:
    """T_world_cam and an inlier mask from cv2.solvePnPRansac (P3P minimal sets), or (None, all-False)."""
    inliers = np.zeros(len(uv), bool)
    if len(uv) < 6:
        return None, inliers
    ok, rvec, tvec, idx = cv2.solvePnPRansac(
        X_world.astype(np.float64), uv.astype(np.float64), K, None, iterationsCount=iterations,
        reprojectionError=reprojection_px, confidence=confidence, flags=cv2.SOLVEPNP_AP3P)
    if not ok or idx is None or len(idx) < 6:
        return None, inliers
    inliers[idx.ravel()] = True
    T_cam_world = np.eye(4)
    T_cam_world[:3, :3] = cv2.Rodrigues(rvec)[0]
    T_cam_world[:3, 3] = tvec.ravel()
    return invert(T_cam_world), inliers


def reprojection_chi2(K: np.ndarray, T_cam_world: np.ndarray, X_world: np.ndarray, uv: np.ndarray,
                      sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Whitened squared reprojection errors and depths of N points."""
    Xc = X_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = Xc[:, 2]
    safe = np.where(z > 1e-6, z, 1e-6)
    e = np.stack([K[0, 0] * Xc[:, 0] / safe + K[0, 2] - uv[:, 0], K[1, 1] * Xc[:, 1] / safe + K[1, 2] - uv[:, 1]], 1)
    return np.sum(e * e, axis=1) / sigma**2, z


@dataclass(frozen=True)
class SubspacePrior:
    """Restricts a motion-only BA to the twists (ω, v) in `basis` (6×k, for T_cam_world ← exp(δ)·T_cam_world), with
    a Gaussian prior of standard deviation `sigma` (in the basis' units) at `T_cam_world` along them."""

    basis: np.ndarray
    T_cam_world: np.ndarray
    sigma: float


def _gauss_newton(K: np.ndarray, T_cam_world: np.ndarray, X: np.ndarray, uv: np.ndarray, sigma: float,
                  huber_k: float | None, iterations: int, within: SubspacePrior | None = None) -> np.ndarray:
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    T = T_cam_world.copy()
    for _ in range(iterations):
        Xc = X @ T[:3, :3].T + T[:3, 3]
        front = Xc[:, 2] > 1e-3  # a point behind the camera has no usable gradient: leave it out of this step
        if front.sum() < 3:
            break
        Xc, obs = Xc[front], uv[front]
        iz = 1.0 / Xc[:, 2]
        x, y = Xc[:, 0] * iz, Xc[:, 1] * iz  # normalised coordinates
        e = np.stack([fx * x + cx - obs[:, 0], fy * y + cy - obs[:, 1]], axis=1)
        J = np.zeros((len(Xc), 2, 6))
        # Jacobian of the pixel w.r.t. the left perturbation T ← exp(δ)·T, δ = (ω, v): closed form of
        # d(pixel)/d(Xc) · [−[Xc]×  I]
        J[:, 0, 0], J[:, 0, 1], J[:, 0, 2] = -fx * x * y, fx * (1 + x * x), -fx * y
        J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = -fy * (1 + y * y), fy * x * y, fy * x
        J[:, 0, 3], J[:, 0, 4], J[:, 0, 5] = fx * iz, 0.0, -fx * x * iz
        J[:, 1, 3], J[:, 1, 4], J[:, 1, 5] = 0.0, fy * iz, -fy * y * iz
        w = np.ones(len(Xc))
        if huber_k is not None:
            s = np.sqrt(np.sum(e * e, axis=1)) / sigma
            w = np.where(s <= huber_k, 1.0, huber_k / np.maximum(s, 1e-12))
        sw = np.sqrt(w)[:, None]
        A = (J * sw[:, :, None]).reshape(-1, 6)
        if within is not None:  # steps only within span(basis): δ = basis·β
            A = A @ within.basis
        H = A.T @ A
        b = A.T @ (e * sw).reshape(-1)
        if within is not None:  # the prior's residual basisᵀ·log(T·T_prior⁻¹), weighted (pixel σ / prior σ)²
            weight = (sigma / within.sigma) ** 2
            H += weight * np.eye(len(H))
            b += weight * (within.basis.T @ se3_log(T @ invert(within.T_cam_world)))
        try:
            delta = -np.linalg.solve(H + 1e-9 * np.eye(len(H)), b)
        except np.linalg.LinAlgError:
            break
        if within is not None:
            delta = within.basis @ delta
        T = se3_exp(delta) @ T
        if np.abs(delta).max() < 1e-7:
            break
    return T


def refine_pose(K: np.ndarray, T_world_cam: np.ndarray, X_world: np.ndarray, uv: np.ndarray, sigma: float = 1.0,
                chi2_threshold: float = CHI2_2D, rounds: int = 4, iterations: int = 10,
                within: SubspacePrior | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Motion-only BA: the refined T_world_cam and the inlier mask (χ² below threshold, in front of the camera);
    `within`: only along a subspace of the twists, with a prior there."""
    T_cam_world = invert(T_world_cam)
    inliers = np.ones(len(uv), bool)
    huber_k = float(np.sqrt(chi2_threshold))
    for r in range(rounds):
        if inliers.sum() < 3:
            break
        last = r == rounds - 1
        T_cam_world = _gauss_newton(K, T_cam_world, X_world[inliers], uv[inliers], sigma,
                                    None if last else huber_k, iterations, within)
        chi2, z = reprojection_chi2(K, T_cam_world, X_world, uv, sigma)
        inliers = (chi2 < chi2_threshold) & (z > 0)
    return invert(T_cam_world), inliers
