"""Trajectories: timestamps with `T_world_cam` poses, and their TUM text files (`t tx ty tz qx qy qz qw`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datasets.atomic import atomic_write_text
from datasets.errors import InputError


@dataclass
class Trajectory:
    """N timestamps (float seconds, increasing) and N×4×4 float64 `T_world_cam` poses."""

    t: np.ndarray
    poses: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3, 3]


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """N×3×3 rotations → N×4 quaternions (x, y, z, w), w >= 0 (Shepperd's method, branch-free via the largest term)."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    cand = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    for case in range(4):
        m = k == case
        if not m.any():
            continue
        r = R[m]
        if case == 0:
            s = np.sqrt(1.0 + tr[m]) * 2
            q[m] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                             (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s], axis=1)
        elif case == 1:
            s = np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]) * 2
            q[m] = np.stack([0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                             (r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 2, 1] - r[:, 1, 2]) / s], axis=1)
        elif case == 2:
            s = np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2]) * 2
            q[m] = np.stack([(r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s,
                             (r[:, 1, 2] + r[:, 2, 1]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s], axis=1)
        else:
            s = np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1]) * 2
            q[m] = np.stack([(r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 1, 2] + r[:, 2, 1]) / s,
                             0.25 * s, (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """N×4 quaternions (x, y, z, w) → N×3×3 rotations."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


def write_tum(path: str | Path, traj: Trajectory) -> None:
    """Write a TUM trajectory file atomically."""
    q = rotation_to_quaternion(traj.poses[:, :3, :3]) if len(traj) else np.zeros((0, 4))
    lines = [
        f"{t:.9f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} {qq[0]:.9f} {qq[1]:.9f} {qq[2]:.9f} {qq[3]:.9f}"
        for t, p, qq in zip(traj.t, traj.positions, q)
    ]
    atomic_write_text(path, "# timestamp tx ty tz qx qy qz qw\n" + "".join(l + "\n" for l in lines))


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file; comment lines start with '#'."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: trajectory file not found")
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 8:
            raise InputError(f"{path}:{n}: expected 8 columns 't tx ty tz qx qy qz qw', got {len(parts)}")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise InputError(f"{path}:{n}: not a number in {line!r}") from None
    if not rows:
        raise InputError(f"{path}: no poses in trajectory file")
    a = np.array(rows)
    poses = np.tile(np.eye(4), (len(a), 1, 1))
    poses[:, :3, :3] = quaternion_to_rotation(a[:, 4:8])
    poses[:, :3, 3] = a[:, 1:4]
    return Trajectory(a[:, 0], poses)
