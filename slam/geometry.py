"""Rigid and similarity transforms, pinhole projection and triangulation, vectorised over points (numpy).

Poses are 4×4 `T_a_b` (points in b → a); a similarity is the 4×4 `[s·R t; 0 1]` acting as x ↦ s·R·x + t.
"""
from __future__ import annotations

import math

import cv2
import numpy as np


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform (or a stack of them), without a general matrix inverse."""
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def orthonormalised(T: np.ndarray) -> np.ndarray:
    """T with its rotation block projected onto the nearest rotation (SVD). A pose refined from a composed guess
    keeps the guess's rounding off SO(3), and the constant-velocity model compounds it: about fourfold a frame."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.array(T, np.float64)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


def transform(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Apply a 4×4 rigid or similarity transform to N×3 points."""
    return X @ T[:3, :3].T + T[:3, 3]


def similarity(R: np.ndarray, t: np.ndarray, s: float) -> np.ndarray:
    S = np.eye(4)
    S[:3, :3] = s * R
    S[:3, 3] = t
    return S


def split_similarity(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, s) of a 4×4 similarity [s·R t; 0 1]."""
    s = float(np.cbrt(np.linalg.det(S[:3, :3])))
    return S[:3, :3] / s, S[:3, 3].copy(), s


def invert_similarity(S: np.ndarray) -> np.ndarray:
    R, t, s = split_similarity(S)
    return similarity(R.T, -(R.T @ t) / s, 1.0 / s)


def skew(v: np.ndarray) -> np.ndarray:
    """N×3 vectors → N×3×3 cross-product matrices (a single 3-vector gives one 3×3)."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:  # the hot case (every SE(3) exponential): one array built directly
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    v = v.reshape(-1, 3)
    S = np.zeros((len(v), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return S


def _exp_coefficients(omega: np.ndarray) -> tuple[float, float, float, float]:
    """θ = |ω| and the Rodrigues coefficients sin θ/θ, (1 − cos θ)/θ², (1 − sin θ/θ)/θ² of the SO(3) exponential
    and its left Jacobian (0 for θ < 1e-10, where both are first order)."""
    theta = math.sqrt(float(omega @ omega))
    if theta < 1e-10:
        return theta, 1.0, 0.0, 0.0
    sin_over = math.sin(theta) / theta
    return theta, sin_over, (1 - math.cos(theta)) / theta**2, (1 - sin_over) / theta**2


def _left_jacobian(omega: np.ndarray) -> np.ndarray:
    """V(ω), the translation part of the SE(3) exponential: t = V·v."""
    theta, _, b, c = _exp_coefficients(omega)
    W = skew(omega)
    if theta < 1e-10:
        return np.eye(3) + 0.5 * W
    return np.eye(3) + b * W + c * W @ W


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Exponential map of a twist (ω, v) ∈ R⁶ to a 4×4 rigid transform."""
    omega, v = xi[:3], xi[3:]
    theta, a, b, c = _exp_coefficients(omega)
    W = skew(omega)
    T = np.eye(4)
    if theta < 1e-10:
        T[:3, :3] = np.eye(3) + W
        T[:3, 3] = (np.eye(3) + 0.5 * W) @ v
    else:
        WW = b * W @ W
        T[:3, :3] = np.eye(3) + a * W + WW
        T[:3, 3] = (np.eye(3) + b * W + c * W @ W) @ v
    return T


def adjoint(T: np.ndarray) -> np.ndarray:
    """6×6 adjoint of a rigid transform on twists (ω, v): exp(adjoint(T)·ξ) = T·exp(ξ)·T⁻¹."""
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = A[3:, 3:] = R
    A[3:, :3] = skew(t) @ R
    return A


def se3_log(T: np.ndarray) -> np.ndarray:
    """Twist (ω, v) of a 4×4 rigid transform: the inverse of se3_exp."""
    omega = cv2.Rodrigues(np.ascontiguousarray(T[:3, :3], np.float64))[0].ravel()
    return np.concatenate([omega, np.linalg.solve(_left_jacobian(omega), T[:3, 3])])


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle (radians) of one rotation or a stack of them."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1) / 2
    return np.arccos(np.clip(c, -1.0, 1.0))


def project(K: np.ndarray, T_cam_world: np.ndarray, X_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N×3 world points → (N×2 pixels, N depths); pixels are meaningless where depth <= 0."""
    Xc = transform(T_cam_world, X_world)
    z = Xc[:, 2]
    safe = np.where(np.abs(z) > 1e-9, z, 1e-9)
    uv = np.stack([K[0, 0] * Xc[:, 0] / safe + K[0, 2], K[1, 1] * Xc[:, 1] / safe + K[1, 2]], axis=1)
    return uv, z


def backproject(K: np.ndarray, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """N×2 pixels with N depths (z, metres) → N×3 points in the camera frame."""
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * depth
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * depth
    return np.stack([x, y, depth], axis=1)


def triangulate(K: np.ndarray, T_world_a: np.ndarray, T_world_b: np.ndarray, uv_a: np.ndarray,
                uv_b: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation of N correspondences between two views → N×3 world points (cv2.triangulatePoints)."""
    Pa = K @ invert(T_world_a)[:3]
    Pb = K @ invert(T_world_b)[:3]
    Xh = cv2.triangulatePoints(Pa, Pb, uv_a.T.astype(np.float64), uv_b.T.astype(np.float64))
    w = Xh[3]
    w = np.where(np.abs(w) > 1e-12, w, 1e-12)
    return (Xh[:3] / w).T


def parallax_cosines(X: np.ndarray, centre_a: np.ndarray, centre_b: np.ndarray) -> np.ndarray:
    """cos of the angle at each point between the rays to two camera centres (1 = no parallax)."""
    ra, rb = X - centre_a, X - centre_b
    return np.sum(ra * rb, axis=1) / np.maximum(np.linalg.norm(ra, axis=1) * np.linalg.norm(rb, axis=1), 1e-12)


def fundamental_from_poses(K: np.ndarray, T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    """F with x_bᵀ F x_a = 0 for pixels of the same point in views a and b."""
    T_b_a = invert(T_world_b) @ T_world_a
    E = skew(T_b_a[:3, 3]) @ T_b_a[:3, :3]
    Kinv = np.linalg.inv(K)
    return Kinv.T @ E @ Kinv
