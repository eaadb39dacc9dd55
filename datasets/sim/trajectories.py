"""Ground-robot camera trajectories like the paper's: FB (toward an object and back), SQ1 (one square lap), SQ2 (two).

A path is a list of planar segments (straight runs and constant-radius arcs) traversed with a trapezoidal speed
profile; the camera rides level at a fixed height with a little vibration (small roll/pitch and height jitter).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.trajectory import Trajectory

SEQUENCES = ("fb", "sq1", "sq2")


@dataclass(frozen=True)
class RobotMotion:
    """Motion limits of the simulated ground robot (paper: camera 0.3–0.6 m high, 0.3–0.5 m/s)."""

    speed: float = 0.4  # m/s cruise
    accel: float = 0.4  # m/s² at start/stop and on reversal
    turn_radius: float = 0.5  # m, corner arcs of the square: yaw rate = speed / radius
    camera_height: float = 0.45  # m
    vibration_deg: float = 0.25  # std of roll/pitch jitter
    vibration_height: float = 0.002  # m, std of height jitter
    fps: float = 30.0


def level_camera_rotation(yaw: np.ndarray) -> np.ndarray:
    """World (z up) from a level camera looking along `yaw`: optical x right, y down, z forward."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((len(yaw), 3, 3))
    R[:, :, 0] = np.stack([s, -c, np.zeros_like(c)], axis=1)  # x: right
    R[:, :, 1] = np.array([0.0, 0.0, -1.0])  # y: down
    R[:, :, 2] = np.stack([c, s, np.zeros_like(c)], axis=1)  # z: forward
    return R


def _small_rotations(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Rotations about the optical z (roll) and x (pitch) axes, applied in the camera frame."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    Rz = np.zeros((len(roll), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cr, -sr, sr, cr, 1
    Rx = np.zeros((len(roll), 3, 3))
    Rx[:, 0, 0], Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = 1, cp, -sp, sp, cp
    return Rz @ Rx


def _trapezoid_distance(length: float, speed: float, accel: float, fps: float) -> np.ndarray:
    """Arc-length positions at frame times for a start-at-rest, stop-at-rest run of `length` metres."""
    t_acc = speed / accel
    d_acc = 0.5 * accel * t_acc**2
    if 2 * d_acc > length:  # never reaches cruise speed
        t_acc = np.sqrt(length / accel)
        d_acc, speed = length / 2, accel * t_acc
    t_cruise = (length - 2 * d_acc) / speed
    total = 2 * t_acc + t_cruise
    t = np.arange(0.0, total + 1e-9, 1.0 / fps)
    s = np.where(
        t < t_acc,
        0.5 * accel * t**2,
        np.where(
            t < t_acc + t_cruise,
            d_acc + speed * (t - t_acc),
            length - 0.5 * accel * np.clip(total - t, 0, None) ** 2,
        ),
    )
    return np.append(s, length) if s[-1] < length - 1e-9 else s


def _square_lap(corner: np.ndarray, side: float, radius: float, laps: int, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Dense samples (xy, yaw) of `laps` counter-clockwise laps of a square with rounded corners, start = end."""
    straight = side - 2 * radius
    pts, yaws = [], []
    heading = 0.0
    p = corner + np.array([radius, 0.0])
    for _ in range(laps):
        for _ in range(4):
            d = np.array([np.cos(heading), np.sin(heading)])
            u = np.linspace(0, 1, n // 8, endpoint=False)[:, None]
            pts.append(p + u * straight * d)
            yaws.append(np.full(len(u), heading))
            p = p + straight * d
            centre = p + radius * np.array([-d[1], d[0]])  # left turn
            a = np.linspace(0, np.pi / 2, n // 8, endpoint=False)
            start_ang = heading - np.pi / 2
            pts.append(centre + radius * np.stack([np.cos(start_ang + a), np.sin(start_ang + a)], axis=1))
            yaws.append(heading + a)
            heading += np.pi / 2
            p = centre + radius * np.array([np.cos(heading - np.pi / 2), np.sin(heading - np.pi / 2)])
    pts.append(p[None])
    yaws.append(np.array([heading]))
    return np.concatenate(pts), np.concatenate(yaws)


def _resample_by_arclength(xy: np.ndarray, yaw: np.ndarray, s_query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    return (
        np.stack([np.interp(s_query, s, xy[:, 0]), np.interp(s_query, s, xy[:, 1])], axis=1),
        np.interp(s_query, s, yaw),
    )


def make_trajectory(
    seq: str,
    drive_centre: np.ndarray,
    drive_half_side: float,
    fb_target: np.ndarray,
    motion: RobotMotion = RobotMotion(),
    seed: int = 0,
    t0: float = 0.0,
) -> Trajectory:
    """T_world_cam of IR1 at `motion.fps` for sequence `seq` ('fb', 'sq1' or 'sq2') inside the free drive area."""
    seq = seq.lower()
    if seq not in SEQUENCES:
        raise ValueError(f"unknown sequence {seq!r}; expected one of {', '.join(SEQUENCES)}")
    centre = np.asarray(drive_centre, dtype=np.float64)[:2]
    if seq == "fb":
        target = np.asarray(fb_target, dtype=np.float64)[:2]
        to_target = target - centre
        heading = np.arctan2(to_target[1], to_target[0])
        d = to_target / np.linalg.norm(to_target)
        start = centre - d * 0.6 * drive_half_side
        run = max(0.5, np.linalg.norm(target - start) - 0.9)  # stop ~0.9 m short of the object
        s_out = _trapezoid_distance(run, motion.speed, motion.accel, motion.fps)
        s = np.concatenate([s_out, run - s_out[1:]])  # drive in, then reverse out along the same line
        xy = start + s[:, None] * d
        yaw = np.full(len(s), heading)
    else:
        laps = 1 if seq == "sq1" else 2
        side = 2 * drive_half_side - 0.2
        corner = centre - side / 2
        dense_xy, dense_yaw = _square_lap(corner, side, motion.turn_radius, laps)
        length = laps * (4 * (side - 2 * motion.turn_radius) + 2 * np.pi * motion.turn_radius)
        s = _trapezoid_distance(length, motion.speed, motion.accel, motion.fps)
        xy, yaw = _resample_by_arclength(dense_xy, dense_yaw, s)

    return level_poses(xy, yaw, motion, seed, t0)


def level_poses(xy: np.ndarray, yaw: np.ndarray, motion: RobotMotion, seed: int, t0: float) -> Trajectory:
    """A level camera at `motion.camera_height` riding the planar path (xy, yaw) at `motion.fps`, with seeded
    chassis vibration."""
    rng = np.random.default_rng(seed)
    n = len(xy)
    # vibration: white noise low-passed by a short moving average, so it looks like chassis shake, not pixel noise
    kernel = np.ones(5) / 5

    def shake(std: float) -> np.ndarray:
        return np.convolve(rng.normal(0, std * np.sqrt(5), n + 4), kernel, mode="valid")

    roll, pitch = np.deg2rad(shake(motion.vibration_deg)), np.deg2rad(shake(motion.vibration_deg))
    z = motion.camera_height + shake(motion.vibration_height)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = level_camera_rotation(yaw) @ _small_rotations(roll, pitch)
    poses[:, :3, 3] = np.column_stack([xy, z])
    return Trajectory(t0 + np.arange(n) / motion.fps, poses)


def decimate(traj: Trajectory, every: int) -> Trajectory:
    """Keep every `every`-th pose (e.g. 30 fps → 15 fps with 2)."""
    return Trajectory(traj.t[::every], traj.poses[::every])
