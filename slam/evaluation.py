"""Trajectory accuracy: timestamp association, Umeyama alignment, ATE and RPE (the conventions of evo)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.trajectory import Trajectory
from slam.geometry import rotation_angle


@dataclass
class ErrorStats:
    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    n: int

    @staticmethod
    def of(errors: np.ndarray) -> "ErrorStats":
        e = np.asarray(errors, dtype=np.float64)
        return ErrorStats(float(np.sqrt(np.mean(e**2))), float(e.mean()), float(np.median(e)), float(e.std()),
                          float(e.min()), float(e.max()), int(len(e)))


@dataclass
class Alignment:
    """x_gt ≈ scale · R · x_est + t."""

    R: np.ndarray
    t: np.ndarray
    scale: float

    def apply(self, traj: Trajectory) -> Trajectory:
        poses = traj.poses.copy()
        poses[:, :3, :3] = self.R @ poses[:, :3, :3]
        poses[:, :3, 3] = self.scale * traj.positions @ self.R.T + self.t
        return Trajectory(traj.t.copy(), poses)

    def to_estimate_frame(self, positions: np.ndarray) -> np.ndarray:
        """Ground-truth positions (N×3) carried into the estimate's frame, so the two can be drawn together."""
        return (positions - self.t) @ self.R / self.scale


def associate(gt: Trajectory, est: Trajectory, max_dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i_gt, i_est) pairing each estimate with the nearest ground-truth stamp within max_dt, one-to-one."""
    if len(gt) == 0 or len(est) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    j = np.searchsorted(gt.t, est.t)
    lo = np.clip(j - 1, 0, len(gt) - 1)
    hi = np.clip(j, 0, len(gt) - 1)
    nearest = np.where(np.abs(gt.t[lo] - est.t) <= np.abs(gt.t[hi] - est.t), lo, hi)
    ok = np.abs(gt.t[nearest] - est.t) <= max_dt
    i_gt, i_est = nearest[ok], np.nonzero(ok)[0]
    _, first = np.unique(i_gt, return_index=True)  # one estimate per ground-truth stamp
    return i_gt[first], i_est[first]


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool) -> Alignment:
    """Least-squares similarity (or rigid) transform taking src (N×3) onto dst (N×3).

    Umeyama 1991, "Least-squares estimation of transformation parameters between two point patterns".
    """
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1
    R = U @ S @ Vt
    var_s = (xs**2).sum() / len(src)
    scale = float(np.trace(np.diag(D) @ S) / var_s) if with_scale else 1.0
    return Alignment(R, mu_d - scale * R @ mu_s, scale)


@dataclass
class AteResult:
    stats: ErrorStats
    alignment: Alignment
    errors: np.ndarray
    aligned: Trajectory
    gt: Trajectory


def ate(gt: Trajectory, est: Trajectory, align: str = "sim3", max_dt: float = 0.02) -> AteResult:
    """Absolute trajectory error of positions after alignment: 'sim3' (monocular), 'se3' (RGB-D) or 'none'."""
    i_gt, i_est = associate(gt, est, max_dt)
    if len(i_gt) < 3:
        raise ValueError(f"only {len(i_gt)} estimated poses match ground-truth stamps within {max_dt} s")
    g = Trajectory(gt.t[i_gt], gt.poses[i_gt])
    e = Trajectory(est.t[i_est], est.poses[i_est])
    if align == "none":
        al = Alignment(np.eye(3), np.zeros(3), 1.0)
    else:
        al = umeyama(e.positions, g.positions, with_scale=(align == "sim3"))
    aligned = al.apply(e)
    errors = np.linalg.norm(aligned.positions - g.positions, axis=1)
    return AteResult(ErrorStats.of(errors), al, errors, aligned, g)


def rpe(gt: Trajectory, est: Trajectory, delta: int = 1, max_dt: float = 0.02, scale: float = 1.0) -> ErrorStats:
    """Relative pose error (translation, metres) over pose pairs `delta` frames apart (evo_rpe's default unit).

    `scale` rescales the estimate first (from a Sim(3) ATE alignment) so monocular RPE is in metres.
    """
    i_gt, i_est = associate(gt, est, max_dt)
    if len(i_gt) <= delta:
        raise ValueError(f"need more than {delta} associated poses for RPE, have {len(i_gt)}")
    G, E = gt.poses[i_gt], est.poses[i_est].copy()
    E[:, :3, 3] *= scale
    dG = np.linalg.inv(G[:-delta]) @ G[delta:]
    dE = np.linalg.inv(E[:-delta]) @ E[delta:]
    err = np.linalg.inv(dG) @ dE
    return ErrorStats.of(np.linalg.norm(err[:, :3, 3], axis=1))


def path_length(traj: Trajectory) -> float:
    return float(np.linalg.norm(np.diff(traj.positions, axis=0), axis=1).sum())


def still_rmse(gt: Trajectory) -> float:
    """ATE RMSE of an estimate that stood still at the centre of the true positions: the score of one that
    explains none of the motion. A Sim(3) alignment fits the stretch that moved and inflates the rest, so a
    monocular map that collapsed (its scale shrinking a hundredfold along the run) can still post an RMSE that looks
    like tracking; against this baseline it does not."""
    p = gt.positions
    return float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))


def relative_pose_error(gt: Trajectory, t_a: float, t_b: float, S_a_b: np.ndarray,
                        max_dt: float = 0.02) -> tuple[float, float] | None:
    """How far a measured relative pose S_a_b (4×4, rigid or [s·R t]) between the poses at t_a and t_b is from the
    ground truth's: rotation in degrees and translation (in a's frame, S_a_b's units); None without ground truth
    within max_dt of both."""
    nearest = [int(np.argmin(np.abs(gt.t - t))) for t in (t_a, t_b)]
    if any(abs(gt.t[i] - t) > max_dt for i, t in zip(nearest, (t_a, t_b))):
        return None
    T_a_b = np.linalg.inv(gt.poses[nearest[0]]) @ gt.poses[nearest[1]]
    R = S_a_b[:3, :3] / np.cbrt(np.linalg.det(S_a_b[:3, :3]))
    return (float(np.degrees(rotation_angle(T_a_b[:3, :3].T @ R))),
            float(np.linalg.norm(S_a_b[:3, 3] - T_a_b[:3, 3])))
