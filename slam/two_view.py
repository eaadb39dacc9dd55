"""Monocular initialisation: relative pose and structure from two views, homography or essential matrix.

Model selection, scoring and the triangulation checks follow ORB-SLAM (Mur-Artal et al. 2015, Sec. IV): both models
are scored by symmetric transfer error with χ² gates (T_H = 5.99, T_F = 3.84, Γ = 5.99); R_H = S_H / (S_H + S_F) above
0.45 selects the homography. Each decomposition is triangulated and the one with clearly the most points in front of
both cameras (or with too little parallax to tell), at low reprojection error, wins; it must give min_points points
with parallax, a quarter of them above min_parallax_deg; anything ambiguous is refused, a plane's twofold homography
decomposition included. The essential model also needs a quarter of the matches to move min_parallax_deg's worth of
pixels beyond what a pure rotation explains.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from slam.geometry import invert, parallax_cosines, project, triangulate

CHI2_H, CHI2_F, GAMMA = 5.991, 3.841, 5.991


@dataclass
class TwoViewReconstruction:
    """Structure in view 0's camera frame; T_0_1 maps view-1 camera coordinates into view 0's (unit baseline)."""

    T_0_1: np.ndarray
    points: np.ndarray
    match_index: np.ndarray
    model: str
    ratio_h: float
    parallax_deg: float  # exceeded by a quarter of the points


@dataclass(frozen=True)
class TwoViewRefusal:
    """Why two views gave no reconstruction. `too_few_inliers`: no model fits enough of the matches, so the views
    share too little of the scene; a later view shares even less with the same reference."""

    reason: str
    too_few_inliers: bool = False


@dataclass(frozen=True)
class TwoViewOptions:
    sigma: float = 1.0
    homography_ratio: float = 0.45
    min_parallax_deg: float = 1.0
    min_points: int = 50
    good_fraction: float = 0.75


def _transfer_chi2(M: np.ndarray, a: np.ndarray, b: np.ndarray, sigma: float) -> np.ndarray:
    """Whitened squared distance of b from the homography transfer of a."""
    ah = np.column_stack([a, np.ones(len(a))]) @ M.T
    w = np.where(np.abs(ah[:, 2]) > 1e-12, ah[:, 2], 1e-12)
    return np.sum((ah[:, :2] / w[:, None] - b) ** 2, axis=1) / sigma**2


def _epipolar_chi2(F: np.ndarray, a: np.ndarray, b: np.ndarray, sigma: float) -> np.ndarray:
    """Whitened squared distance of b from the epipolar line F·a."""
    lines = np.column_stack([a, np.ones(len(a))]) @ F.T
    num = np.sum(lines[:, :2] * b, axis=1) + lines[:, 2]
    return num**2 / np.maximum(np.sum(lines[:, :2] ** 2, axis=1), 1e-12) / sigma**2


def score_homography(H: np.ndarray, x0: np.ndarray, x1: np.ndarray, sigma: float) -> tuple[float, np.ndarray]:
    """ORB-SLAM's S_H and the matches inside both χ² gates."""
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return 0.0, np.zeros(len(x0), bool)
    c1, c0 = _transfer_chi2(H, x0, x1, sigma), _transfer_chi2(Hinv, x1, x0, sigma)
    score = np.where(c1 < CHI2_H, GAMMA - c1, 0).sum() + np.where(c0 < CHI2_H, GAMMA - c0, 0).sum()
    return float(score), (c1 < CHI2_H) & (c0 < CHI2_H)


def score_fundamental(F: np.ndarray, x0: np.ndarray, x1: np.ndarray, sigma: float) -> tuple[float, np.ndarray]:
    """ORB-SLAM's S_F and the matches inside both χ² gates."""
    c1, c0 = _epipolar_chi2(F, x0, x1, sigma), _epipolar_chi2(F.T, x1, x0, sigma)
    score = np.where(c1 < CHI2_F, GAMMA - c1, 0).sum() + np.where(c0 < CHI2_F, GAMMA - c0, 0).sum()
    return float(score), (c1 < CHI2_F) & (c0 < CHI2_F)


def rotation_compensated_displacement(K: np.ndarray, x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
    """Pixel distance of each x1 from x0 carried by the best pure rotation of the rays (Kabsch 1976): the image motion
    that only a translation explains, whatever the decomposition."""
    Kinv = np.linalg.inv(K)
    r0 = np.column_stack([x0, np.ones(len(x0))]) @ Kinv.T
    r1 = np.column_stack([x1, np.ones(len(x1))]) @ Kinv.T
    r0 /= np.linalg.norm(r0, axis=1, keepdims=True)
    r1 /= np.linalg.norm(r1, axis=1, keepdims=True)
    U, _, Vt = np.linalg.svd(r1.T @ r0)
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt  # argmin Σ‖r1 − R·r0‖²
    p = (r0 @ R.T) @ K.T
    return np.linalg.norm(p[:, :2] / p[:, 2:3] - x1, axis=1)


def _check_motion(K: np.ndarray, R: np.ndarray, t: np.ndarray, x0: np.ndarray, x1: np.ndarray,
                  sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate with view 1 = [R|t]·view 0 (ORB-SLAM's CheckRT). consistent: reprojection < 2σ in both views
    and in front of both, except that a point with almost no parallax may fall behind (its depth is noise: forward
    motion has many such points near the epipole, and refusing them favours a wrong, sideways motion); mappable:
    consistent, in front and with parallax."""
    T_1_0 = np.eye(4)
    T_1_0[:3, :3], T_1_0[:3, 3] = R, t / max(np.linalg.norm(t), 1e-12)
    T_0_1 = invert(T_1_0)
    X = triangulate(K, np.eye(4), T_0_1, x0, x1)
    uv0, z0 = project(K, np.eye(4), X)
    uv1, z1 = project(K, T_1_0, X)
    err = np.maximum(np.sum((uv0 - x0) ** 2, 1), np.sum((uv1 - x1) ** 2, 1))
    cosp = parallax_cosines(X, np.zeros(3), T_0_1[:3, 3])
    parallax = cosp < 0.99998
    front = (z0 > 0) & (z1 > 0)
    consistent = np.isfinite(X).all(1) & (err < 4 * sigma**2) & (front | ~parallax)
    return consistent, consistent & front & parallax, X, cosp


def reconstruct(K: np.ndarray, x0: np.ndarray, x1: np.ndarray,
                options: TwoViewOptions = TwoViewOptions()
                ) -> tuple[TwoViewReconstruction, None] | tuple[None, TwoViewRefusal]:
    """Relative pose and points from matched pixels, or None and why it was refused."""
    if len(x0) < 8:
        return None, TwoViewRefusal(f"only {len(x0)} matches", too_few_inliers=True)
    x0, x1 = x0.astype(np.float64), x1.astype(np.float64)
    s = options.sigma
    # USAC with local optimisation: plain RANSAC's minimal-sample model is several times less accurate
    H, _ = cv2.findHomography(x0, x1, cv2.USAC_ACCURATE, np.sqrt(CHI2_H) * s, maxIters=1000, confidence=0.999)
    E, _ = cv2.findEssentialMat(x0, x1, K, cv2.USAC_ACCURATE, 0.999, np.sqrt(CHI2_F) * s)
    if E is None or H is None:
        return None, TwoViewRefusal("no model fits the matches", too_few_inliers=True)
    Kinv = np.linalg.inv(K)
    best_F = max(((Kinv.T @ E[i:i + 3] @ Kinv) for i in range(0, len(E), 3)),
                 key=lambda F: score_fundamental(F, x0, x1, s)[0])
    E = K.T @ best_F @ K
    s_h, in_h = score_homography(H, x0, x1, s)
    s_f, in_f = score_fundamental(best_F, x0, x1, s)
    ratio_h = s_h / max(s_h + s_f, 1e-12)
    if ratio_h > options.homography_ratio:
        model, inliers = "homography", in_h
        _, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
        motions = [(R, t.ravel()) for R, t in zip(Rs, ts)]
    else:
        model, inliers = "essential", in_f
        R1, R2, t = cv2.decomposeEssentialMat(E)
        t = t.ravel()
        motions = [(R1, t), (R1, -t), (R2, t), (R2, -t)]
    idx = np.flatnonzero(inliers)
    if len(idx) < options.min_points:
        return None, TwoViewRefusal(f"{model}: only {len(idx)} inliers", too_few_inliers=True)
    # parallax seen in the pixels before any decomposition: with less, a sideways motion with a compensating rotation
    # fits an essential matrix about as well as the true forward one and shows parallax the views do not have (a
    # plane's homography keeps the translation in its perspective part, so it is not held to this)
    shift = float(np.percentile(rotation_compensated_displacement(K, x0[idx], x1[idx]), 75))
    min_shift = K[0, 0] * np.radians(options.min_parallax_deg)
    if model == "essential" and shift < min_shift:
        return None, TwoViewRefusal(f"parallax: a quarter of the matches move {shift:.1f} px beyond a rotation, "
                                    f"need {min_shift:.1f}")
    trials = [_check_motion(K, R, t, x0[idx], x1[idx], s) for R, t in motions]
    n_good = np.array([consistent.sum() for consistent, _, _, _ in trials])
    n_mappable = np.array([mappable.sum() for _, mappable, _, _ in trials])
    best = int(np.lexsort((-n_mappable, -n_good))[0])
    _, mappable, X, cosp = trials[best]
    # a rival explains about as many points: the views cannot tell the motions apart (ORB-SLAM's rule). For a plane
    # this is the homography's twofold ambiguity (translation and normal swapped): preferring the decomposition with
    # more parallax picks the wrong one for forward motion over a floor, as it picks the right one for sideways
    # motion along a wall
    rival = n_good > 0.75 * n_good[best]
    rival[best] = False
    if rival.any():
        other = int(np.flatnonzero(rival)[0])
        return None, TwoViewRefusal(f"{model}: ambiguous decomposition ({n_good[best]} vs {n_good[other]} good "
                                    "points)")
    if n_good[best] < max(options.min_points, options.good_fraction * len(idx)):
        return None, TwoViewRefusal(f"{model}: {n_good[best]} of {len(idx)} inliers triangulate well")
    if mappable.sum() < options.min_points:
        return None, TwoViewRefusal(f"{model}: {mappable.sum()} points with parallax, need {options.min_points}")
    # ORB-SLAM tests the 50th largest parallax of typically hundreds of points, not the median, which forward
    # motion keeps low with the many points near the epipole while the points around them triangulate well; with
    # the few points of a small image, the parallax a quarter of them exceed plays that part
    parallax = float(np.degrees(np.arccos(np.clip(np.percentile(cosp[mappable], 25), -1, 1))))
    if parallax < options.min_parallax_deg:
        return None, TwoViewRefusal(f"{model}: parallax {parallax:.2f}° below {options.min_parallax_deg}° "
                                    "(upper quartile)")
    R, t = motions[best]
    T_1_0 = np.eye(4)
    T_1_0[:3, :3], T_1_0[:3, 3] = R, t / np.linalg.norm(t)
    return TwoViewReconstruction(invert(T_1_0), X[mappable], idx[mappable], model, float(ratio_h), parallax), None
