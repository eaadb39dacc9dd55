"""Many laps of the drive area, each a little different: the honest stand-in for a long drive in one room.

A looped render replays byte-identical laps, so a SLAM never sees the room again from another place (issue 26: the
map must stay the size of the place, not of the time). Here the robot drives `laps` counter-clockwise laps of the
rounded square in one continuous run, and each lap draws (seeded) its own lane, up to `MAX_INSET` inward of the
square's, and its own cruise speed, ±`SPEED_SPREAD` of the given one. The lane changes smoothly over the last quarter
of a lap, the speed within the robot's acceleration, and the run starts at a seeded point of the lap, so frames sample
every lap at another phase.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.sim.trajectories import RobotMotion, level_poses
from datasets.trajectory import Trajectory

MAX_INSET = 0.3  # m: a lap's lane lies up to this far inside the square's
SPEED_SPREAD = 0.25  # a lap's cruise speed is the given one times 1 ± this
SAMPLES_PER_LAP = 2000


@dataclass(frozen=True)
class LapPlan:
    """What each lap draws: its lane (inset of the square, m), its cruise speed (m/s), and where the run starts."""

    insets: np.ndarray
    speeds: np.ndarray
    start_phase: float  # fraction of a lap


def plan_laps(laps: int, speed: float, seed: int) -> LapPlan:
    """The seeded per-lap draws for `laps` laps around cruise `speed`."""
    rng = np.random.default_rng([seed, laps])
    return LapPlan(rng.uniform(0.0, MAX_INSET, laps), speed * (1 + rng.uniform(-SPEED_SPREAD, SPEED_SPREAD, laps)),
                   float(rng.uniform(0.0, 1.0)))


def _rounded_square(frac: np.ndarray, side: np.ndarray, radius: float) -> np.ndarray:
    """Points at arc-length fraction `frac` of counter-clockwise rounded squares of `side` centred on the origin,
    starting at the bottom edge's left end (where trajectories' square laps start)."""
    straight = side - 2 * radius
    arc = np.pi / 2 * radius
    s = (frac % 1.0) * (4 * (straight + arc))
    out = np.zeros((len(s), 2))
    for edge in range(4):
        heading = edge * np.pi / 2
        d = np.array([np.cos(heading), np.sin(heading)])
        left = np.array([-d[1], d[0]])
        begin = edge * (straight + arc)
        # the edge's straight starts `radius` past its corner: the centre's offset is -half the side along `left`
        p0 = -(side / 2)[:, None] * left - (straight / 2)[:, None] * d
        on_straight = (s >= begin) & (s < begin + straight)
        u = (s - begin)[:, None]
        out[on_straight] = (p0 + u * d)[on_straight]
        on_arc = (s >= begin + straight) & (s < begin + straight + arc)
        centre = p0 + straight[:, None] * d + radius * left
        a = ((s - begin - straight) / radius)[:, None]
        ang = heading - np.pi / 2 + a
        out[on_arc] = (centre + radius * np.concatenate([np.cos(ang), np.sin(ang)], axis=1))[on_arc]
    return out


def _speed_profile(length: float, target: np.ndarray, s_target: np.ndarray, accel: float, fps: float) -> np.ndarray:
    """Arc-length positions at frame times: from rest to rest over `length`, following the cruise speed `target`
    (given at arc lengths `s_target`) within `accel`."""
    s, v, out = 0.0, 0.0, [0.0]
    dv = accel / fps
    while length - s > 1e-4:
        want = float(np.interp(s, s_target, target))
        # stopping from v in steps of dv takes v²/2a + v/2fps: keep that within what is left
        stop = accel * (np.sqrt(0.25 / fps**2 + 2 * (length - s) / accel) - 0.5 / fps)
        v = min(float(np.clip(want, v - dv, v + dv)), stop)
        v = max(v, dv)  # never stall short of the end
        s = min(length, s + v / fps)
        out.append(s)
    return np.asarray(out)


def laps_trajectory(drive_centre: np.ndarray, drive_half_side: float, laps: int, motion: RobotMotion = RobotMotion(),
                    seed: int = 0, t0: float = 0.0) -> Trajectory:
    """T_world_cam of IR1 at `motion.fps` for `laps` laps of the drive area, each with its own lane and speed."""
    if laps < 1:
        raise ValueError(f"laps must be >= 1, got {laps}")
    plan = plan_laps(laps, motion.speed, seed)
    side = 2 * drive_half_side - 0.2 - 2 * plan.insets  # the outermost lane is sq1's square
    u = np.linspace(0.0, laps, laps * SAMPLES_PER_LAP + 1)  # laps driven
    k = np.minimum(u.astype(int), laps - 1)
    blend = np.clip((u - k - 0.75) / 0.25, 0.0, 1.0)
    blend = blend * blend * (3 - 2 * blend)  # smoothstep: a lane change with no kink
    side_u = side[k] + (side[np.minimum(k + 1, laps - 1)] - side[k]) * blend
    xy = np.asarray(drive_centre, dtype=np.float64)[:2] + _rounded_square(u + plan.start_phase, side_u,
                                                                           motion.turn_radius)
    s_dense = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    speed_u = plan.speeds[k] + (plan.speeds[np.minimum(k + 1, laps - 1)] - plan.speeds[k]) * blend
    s = _speed_profile(float(s_dense[-1]), speed_u, s_dense, motion.accel, motion.fps)
    tangent = np.gradient(xy, s_dense, axis=0)
    yaw_dense = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    xy_t = np.stack([np.interp(s, s_dense, xy[:, 0]), np.interp(s, s_dense, xy[:, 1])], axis=1)
    return level_poses(xy_t, np.interp(s, s_dense, yaw_dense), motion, seed, t0)
