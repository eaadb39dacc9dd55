"""The paper's FB/SQ1/SQ2 in the simulator: planar 30 Hz paths with the real recordings' duration, path length,
speed while moving and peak yaw rate (../shared/DESIGN.md, "The paper's sequences"), one variant per light level.

`paper-fb`, `paper-sq1`, `paper-sq2` take the variant of the light they are rendered under (ELL or LL: the paper
drove each light level separately, and SQ2 at ELL is three times faster); `paper-sq2-ell` etc. pin a variant, e.g.
to render the ELL path in a well-lit room. The old `fb`/`sq1`/`sq2` (datasets.sim.trajectories) are unchanged.

Shapes: FB drives a straight forward and reverses back without turning; small steering corrections (a sinusoidal
weave of a few degrees) give the real run's peak yaw rate. SQ laps go anticlockwise round a rectangle with rounded
corners (clothoid easing in and out of a circular arc whose radius gives the peak yaw rate at cruise speed), starting
and ending at rest mid-way along a long side. The robot stands still for the rest of the recording's duration,
split between the start, the FB reversal and the end. Each path is placed where it keeps farthest from the room's
obstacles (datasets.sim.free_floor), a lap made squarer where a room has no space for 5:3.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.errors import InputError
from datasets.sim.free_floor import free_floor, place_path, rotation_2d
from datasets.sim.scene import Scene
from datasets.sim.trajectories import level_camera_rotation
from datasets.trajectory import Trajectory

PAPER_SEQUENCES = ("paper-fb", "paper-sq1", "paper-sq2")
PAPER_LIGHTS = ("ell", "ll")
PAPER_NAMES = PAPER_SEQUENCES + tuple(f"{s}-{light}" for s in PAPER_SEQUENCES for light in PAPER_LIGHTS)
FPS = 30.0  # the D455's IR stream in the paper
ACCEL = 0.5  # m/s², start, stop and reversal
# the laps' extent, long to wide: DESIGN's "rounded rectangle about 5 × 3 m" first, squarer where a room is too small
ASPECTS = (5 / 3, 1.45, 1.25, 1.0)
RAMP_S = 0.5  # s of steering from straight to full turn (clothoid easing)
WEAVE_M = 1.2  # wavelength of FB's steering corrections
MOVING_MPS = 0.05  # "while moving": faster than this
DS = 0.002  # m, arc-length step of the dense path


@dataclass(frozen=True)
class PaperTarget:
    """One real recording's figures; `laps` for SQ, `out_m` (the forward straight) for FB."""

    seq: str
    light: str
    duration_s: float
    path_m: float
    speed_mps: float
    peak_yaw_dps: float
    frames: int  # IR frames in the real recording (it dropped some: fewer than 30 Hz × duration)
    laps: float = 0.0
    out_m: float = 0.0

    @property
    def name(self) -> str:
        return f"paper-{self.seq}-{self.light}"


# DESIGN.md's table. FB LL drove 7.9 m: a 4.6 m straight (the short end of DESIGN's 4.6-5.1 m) and 3.3 m back.
TARGETS: dict[tuple[str, str], PaperTarget] = {t[:2]: PaperTarget(*t[:7], **t[7]) for t in [
    ("fb", "ell", 33.6, 9.8, 0.31, 4.0, 988, {"out_m": 4.9}),
    ("sq1", "ell", 44.2, 13.7, 0.33, 18.0, 1258, {"laps": 1.0}),
    ("sq2", "ell", 33.2, 27.9, 0.93, 63.0, 881, {"laps": 2.0}),
    ("fb", "ll", 29.6, 7.9, 0.33, 4.0, 862, {"out_m": 4.6}),
    ("sq1", "ll", 55.4, 12.9, 0.32, 21.0, 1631, {"laps": 1.0}),
    ("sq2", "ll", 64.4, 18.1, 0.32, 20.0, 1988, {"laps": 1.5}),  # 1.5 laps recorded
]}


def paper_target(name: str, light: str) -> PaperTarget:
    """The recording that sequence `name` stands for under room light `light`; InputError when there is none."""
    if name not in PAPER_NAMES:
        raise InputError(f"unknown paper sequence {name!r}; expected one of {', '.join(PAPER_NAMES)}")
    parts = name.split("-")
    variant = parts[2] if len(parts) == 3 else light
    if variant not in PAPER_LIGHTS:
        raise InputError(f"--seq {name} has ELL and LL variants and --light {light} is neither: render at --light "
                         f"ell or ll, or pin one, e.g. --seq {name}-ell")
    return TARGETS[(parts[1], variant)]


@dataclass(frozen=True)
class _Plan:
    """A dense planar path (xy and heading at arc length s) and the motion along it."""

    s: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    phases: list[tuple[float, float]]  # (signed run length in m or 0 for a hold, duration s)
    cruise: float


def _cruise_speed(path: float, moving_s: float, runs: int) -> float:
    """Cruise speed whose trapezoidal runs (ACCEL at both ends) cover `path` in `moving_s`:
    path / v + runs · v / ACCEL = moving_s."""
    disc = moving_s**2 - 4 * runs * path / ACCEL
    if disc < 0:
        raise ValueError(f"{path} m in {moving_s} s is out of reach at {ACCEL} m/s²")
    return (moving_s - np.sqrt(disc)) * ACCEL / (2 * runs)


def _run_time(length: float, v: float) -> float:
    return abs(length) / v + v / ACCEL


def _run_distance(tau: np.ndarray, length: float, v: float) -> np.ndarray:
    """Distance covered `tau` s into a trapezoidal run of `length` m at cruise `v` (reaches cruise: long runs)."""
    total, t_acc = _run_time(length, v), v / ACCEL
    tau = np.clip(tau, 0.0, total)
    return np.where(tau < t_acc, 0.5 * ACCEL * tau**2,
                    np.where(tau < total - t_acc, 0.5 * v * t_acc + v * (tau - t_acc),
                             abs(length) - 0.5 * ACCEL * (total - tau) ** 2))


def _hold(target: PaperTarget, runs: list[float], v: float) -> float:
    """The recording's time left standing still when its runs are driven at cruise `v`."""
    if min(runs) < v**2 / ACCEL:
        raise ValueError(f"{target.name}: a {min(runs)} m run does not reach {v:.2f} m/s")
    still = target.duration_s - sum(_run_time(run, v) for run in runs)
    if still < 0:
        raise ValueError(f"{target.name}: driving takes longer than the recording's {target.duration_s} s")
    return still


def _integrate(kappa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading and xy along a path of curvature `kappa` sampled every DS metres, starting at the origin along +x."""
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * DS)])
    step = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(0.5 * (step[1:] + step[:-1]) * DS, axis=0)])
    return heading, xy


def _fb_plan(target: PaperTarget) -> _Plan:
    back = target.path_m - target.out_m
    v = _cruise_speed(target.path_m, target.path_m / target.speed_mps, runs=2)
    hold = _hold(target, [target.out_m, back], v) / 3
    s = np.linspace(0.0, target.out_m, int(round(target.out_m / DS)) + 1)
    wavelength = target.out_m / max(1, round(target.out_m / WEAVE_M))  # whole periods: back on the line at the end
    # heading = A sin(2πs/λ); its rate at cruise peaks at v·A·2π/λ
    amplitude = np.radians(target.peak_yaw_dps) * wavelength / (2 * np.pi * v)
    kappa = amplitude * 2 * np.pi / wavelength * np.cos(2 * np.pi * s / wavelength)
    heading, xy = _integrate(kappa)
    return _Plan(s, xy, heading, [(0.0, hold), (target.out_m, _run_time(target.out_m, v)), (0.0, hold),
                                  (-back, _run_time(back, v)), (0.0, hold)], v)


def lap_geometry(lap_m: float, v: float, peak_yaw_dps: float, aspect: float) -> tuple[float, float, float, float]:
    """(long straight, short straight, corner radius, easing length) of a rounded-rectangle lap of `lap_m` whose
    corners turn at `peak_yaw_dps` at speed `v`, its sides shared so that its extent is `aspect` long to wide."""
    radius = v / np.radians(peak_yaw_dps)
    ease = min(v * RAMP_S, 0.5 * np.pi * radius / 2)
    corner = np.pi * radius / 2 + ease  # the length of _corner's pieces
    sides = (lap_m - 4 * corner) / 2  # one long plus one short straight
    reach = _corner_reach(radius, ease)
    # extent (long + 2 reach) : (short + 2 reach) = aspect
    long_side = float(np.clip((aspect * sides + 2 * reach * (aspect - 1)) / (1 + aspect), 0.0, sides))
    if long_side < 0.5:
        raise ValueError(f"a {lap_m} m lap cannot turn at {peak_yaw_dps}°/s")
    return long_side, sides - long_side, radius, ease


def _corner(radius: float, ease: float) -> list[tuple[float, float]]:
    """A 90° left turn as (length, curvature at its end) pieces: ease in, arc, ease out (angle = (ease + arc) / r)."""
    return [(ease, 1.0 / radius), (np.pi * radius / 2 - ease, 1.0 / radius), (ease, 0.0)]


def _curve(pieces: list[tuple[float, float]], length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc length, heading and xy of a path that starts straight and whose curvature changes linearly along each
    (length, curvature at its end) piece, sampled every DS over its first `length` metres."""
    knots = np.concatenate([[0.0], np.cumsum([piece[0] for piece in pieces])])
    s = np.linspace(0.0, length, int(round(length / DS)) + 1)
    heading, xy = _integrate(np.interp(s, knots, [0.0] + [piece[1] for piece in pieces]))
    return s, heading, xy


def _corner_reach(radius: float, ease: float) -> float:
    """How far a 90° eased corner carries the robot along its entry direction (and, by symmetry, across it)."""
    pieces = _corner(radius, ease)
    return float(_curve(pieces, sum(piece[0] for piece in pieces))[2][-1, 0])


def _lap_plan(target: PaperTarget, aspect: float) -> _Plan:
    v = _cruise_speed(target.path_m, target.path_m / target.speed_mps, runs=1)
    long_side, short_side, radius, ease = lap_geometry(target.path_m / target.laps, v, target.peak_yaw_dps, aspect)
    corner, half, short = _corner(radius, ease), [(long_side / 2, 0.0)], [(short_side, 0.0)]
    lap = half + corner + short + corner + half + half + corner + short + corner + half  # from mid-way along a side
    s, heading, xy = _curve(lap * int(np.ceil(target.laps)), target.path_m)
    hold = _hold(target, [target.path_m], v) / 2
    return _Plan(s, xy, heading, [(0.0, hold), (target.path_m, _run_time(target.path_m, v)), (0.0, hold)], v)


def plan(target: PaperTarget, aspect: float = ASPECTS[0]) -> _Plan:
    """The path and motion of `target` in its own frame (start at the origin, heading +x); `aspect` shapes laps."""
    return _fb_plan(target) if target.seq == "fb" else _lap_plan(target, aspect)


def arc_length_at(p: _Plan, t: np.ndarray) -> np.ndarray:
    """Where along the path the robot is at times `t` (s from the start of the recording)."""
    s = np.zeros_like(t)
    start, position = 0.0, 0.0
    for length, duration in p.phases:
        inside = (t >= start) & (t < start + duration)
        if length:
            s[inside] = position + np.sign(length) * _run_distance(t[inside] - start, length, p.cruise)
            position += length
        else:
            s[inside] = position
        start += duration
    s[t >= start] = position
    return s


@dataclass(frozen=True)
class PaperSequence:
    """A paper sequence placed in a room: its poses, the recording it stands for, and its extent (long, wide, m)."""

    trajectory: Trajectory
    target: PaperTarget
    extent_m: tuple[float, float]


def paper_trajectory(name: str, light: str, scene: Scene, camera_height: float = 0.45,
                     t0: float = 0.0) -> PaperSequence:
    """T_world_cam of IR1 at 30 Hz for paper sequence `name` under `light`, placed on `scene`'s free floor; planar
    (a level camera at a fixed height, as the paper's Vicon truth). InputError if the path does not fit the room."""
    target = paper_target(name, light)
    floor = free_floor(scene)
    aspects = ASPECTS if target.laps else ASPECTS[:1]
    for k, aspect in enumerate(aspects):
        last = k == len(aspects) - 1
        p = plan(target, aspect)
        try:
            label = f"{target.name}, even as a square lap," if last and k else target.name
            theta, offset = place_path(floor, p.xy, label)
            break
        except InputError:
            if last:
                raise
    t = np.arange(int(round(target.duration_s * FPS)) + 1) / FPS
    s = arc_length_at(p, t)
    xy = np.stack([np.interp(s, p.s, p.xy[:, 0]), np.interp(s, p.s, p.xy[:, 1])], axis=1) @ rotation_2d(theta).T
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    poses[:, :3, :3] = level_camera_rotation(np.interp(s, p.s, p.heading) + theta)
    poses[:, :3, 3] = np.column_stack([xy + offset, np.full(len(t), camera_height)])
    extent = p.xy.max(0) - p.xy.min(0)
    return PaperSequence(Trajectory(t0 + t, poses), target, (float(extent.max()), float(extent.min())))
