"""Training pairs from a recording in the D4xx emitter on/off mode (realsense-ros `emitter_on_off`), where IR1's
frames alternate between lit by the projector and not: what a user can record with their own camera, in their rooms.

Every emitter-on frame with an emitter-off frame on both sides makes one pair. Its target is the mean of the two
off frames: the same room without dots, centred in time on the on frame, in IR1's own pixels (no warp). Or, with
target "color", the on frame's colour warped into IR1 (datasets.pairs). Its input is
- "lit": the on frame as recorded, the dots over a lit room;
- "dark": on − off (projector_only), the projector-only image, i.e. what the camera sees in the dark, re-exposed by
  the gain that the camera's auto-exposure would take in the dark, with shot and read noise of a capture at that gain;
- "both": one pair of each.

Pairs that are not of nearly one view are dropped: an off frame more than MAX_GAP_S from the on frame (frames lost
in between), off frames darker on average than MIN_OFF_MEAN (a dark room: no target to learn), and off frames that
moved more than MAX_MOTION_PX apart (their mean would then be a double image, and on − off a trace of edges).

A recording alternates when one of its first PEEK_FRAMES frames has its emitter off (from the per-frame metadata
the bag reader yields as Frame.emitter_on). Recordings that do not alternate keep the colour-warp pairs of
datasets.pairs.
"""
from __future__ import annotations

import itertools
import sys
import zlib
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Iterator

import cv2
import numpy as np

from datasets.camera import Rig
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.pairs import MIN_VALID_TARGET, TrainingPair, build_pair, pairs_from_frames
from datasets.sim.sensor import SensorModel

PAIR_TARGETS = ("off", "color")
PAIR_INPUTS = ("dark", "lit", "both")
PEEK_FRAMES = 30  # one second at 30 fps: the first emitter-off frame of an alternating recording comes long before
MAX_GAP_S = 0.07  # an off frame this close to its on frame: a 15 fps stream or faster, no frame lost in between
MAX_MOTION_PX = 2.0  # apparent motion between the two off frames (apparent_motion); the on frame lies halfway
MIN_OFF_MEAN = 8.0  # grey levels: off frames darker than this are mostly read noise
MOTION_BLUR_SIGMA = 1.5  # px: the motion test compares blurred frames, so sensor noise barely counts
# The re-exposure follows the D4xx auto-exposure as datasets.sim.sensor models it: a mean set point, at most a few
# highlights saturated, a gain of at most max_gain; noise of that sensor, taking the recorded frames at unity gain.
_SENSOR = SensorModel(electrons_per_radiance_s=1.0)  # the radiance scale plays no part here


@dataclass(frozen=True)
class PairOptions:
    """Which pairs an alternating recording gives (None: off target, both inputs); `seed` seeds the dark inputs'
    noise."""

    target: str | None = None
    input: str | None = None
    seed: int = 0

    @property
    def needs_off_frames(self) -> bool:
        return self.target == "off" or self.input in ("dark", "both")


def peek_alternating(frames: Iterable[Frame]) -> tuple[bool, Iterator[Frame]]:
    """(whether one of the first PEEK_FRAMES frames has its emitter off, all the frames again)."""
    frames = iter(frames)
    head = list(itertools.islice(frames, PEEK_FRAMES))
    return any(f.emitter_on is False for f in head), itertools.chain(head, frames)


def apparent_motion(a: np.ndarray, b: np.ndarray) -> float:
    """Typical displacement (px) between two views of a scene along its image gradient (the normal flow; about 2/π
    of the whole motion where edges run every way), from brightness constancy I_t = −∇I·v (Horn & Schunck 1981):
    the mean |I_t| over the mean |∇I|."""
    a, b = (cv2.GaussianBlur(x.astype(np.float32), (0, 0), MOTION_BLUR_SIGMA) for x in (a, b))
    mean = 0.5 * (a + b)
    gx = cv2.Sobel(mean, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(mean, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    return float(np.abs(a - b).mean() / max(float(np.hypot(gx, gy).mean()), 1e-6))


def projector_only(before: np.ndarray, on: np.ndarray, after: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """What IR1 would record lit by the projector alone (H×W uint8): on − off, the gain of the camera's
    auto-exposure for it, then shot and read noise of a capture at that gain (Poisson–Gaussian, Foi et al. 2008, in
    the Gaussian approximation); the difference keeps the frames' own noise as well. on − off is the smaller of
    on − before and on − after: the projector brightens a pixel over both off frames, while an edge that moves
    steadily across it brightens it over one of them only, so the edges' trace of a camera in motion drops out."""
    on = on.astype(np.float32)
    signal = np.clip(np.minimum(on - before, on - after), 0.0, None)
    highlight = float(np.percentile(signal, 100.0 * (1.0 - _SENSOR.ae_max_saturated)))
    gain = min(_SENSOR.max_gain, _SENSOR.ae_setpoint_dn / max(float(signal.mean()), 1e-3),
               255.0 / max(highlight, 1e-3))
    signal *= np.float32(gain)
    dn_per_e = gain / _SENSOR.e_per_dn
    sigma = np.sqrt(signal * np.float32(dn_per_e) + np.float32((_SENSOR.read_noise_e * dn_per_e) ** 2))
    noisy = signal + sigma * rng.standard_normal(signal.shape, dtype=np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


@dataclass
class _Drops:
    """Why on/off triples made no pair."""

    gap: int = 0
    dark: int = 0
    moved: int = 0

    def __str__(self) -> str:
        return (f"{self.gap} more than {MAX_GAP_S * 1e3:g} ms apart, {self.dark} with off frames darker than "
                f"{MIN_OFF_MEAN:g} grey levels, {self.moved} moved more than {MAX_MOTION_PX:g} px between the off "
                "frames")


def _triples(frames: Iterable[Frame]) -> Iterator[tuple[Frame, Frame, Frame]]:
    """Every off, on, off run of three consecutive frames."""
    window: deque[Frame] = deque(maxlen=3)
    for frame in frames:
        window.append(frame)
        if len(window) == 3 and [f.emitter_on for f in window] == [False, True, False]:
            yield window[0], window[1], window[2]


def _onoff_pairs(frames: Iterable[Frame], rig: Rig, source: str, name: str, options: PairOptions,
                 every: int) -> list[list[TrainingPair]]:
    """The pairs of every off, on, off run that passes the checks, one list per input kind (see the module)."""
    target_kind, input_kind = options.target or "off", options.input or "both"
    inputs = ("dark", "lit") if input_kind == "both" else (input_kind,)
    streams: list[list[TrainingPair]] = [[] for _ in inputs]
    drops, triples, usable, no_colour = _Drops(), 0, 0, 0
    for before, on, after in _triples(frames):
        triples += 1
        if max(on.t - before.t, after.t - on.t) > MAX_GAP_S:
            drops.gap += 1
            continue
        if min(float(before.ir.mean()), float(after.ir.mean())) < MIN_OFF_MEAN:
            drops.dark += 1
            continue
        if apparent_motion(before.ir, after.ir) > MAX_MOTION_PX:
            drops.moved += 1
            continue
        if target_kind == "color":
            warped = build_pair(on, rig)
            if warped is None or warped.mask.mean() < MIN_VALID_TARGET:
                no_colour += 1
                continue
            target, mask = warped.target, warped.mask
        else:
            off = 0.5 * (before.ir.astype(np.float32) + after.ir.astype(np.float32))
            target, mask = np.rint(off).astype(np.uint8), np.ones(off.shape, bool)
        usable += 1
        if (usable - 1) % every:
            continue
        for stream, kind in zip(streams, inputs):
            rng = np.random.default_rng([options.seed, zlib.crc32(name.encode()), on.index])
            ir = projector_only(before.ir, on.ir, after.ir, rng) if kind == "dark" else on.ir
            stream.append(TrainingPair(ir, target, mask, on.t, on.index))
    if not usable:
        if not triples:
            raise InputError(f"{source}: no emitter-on frame with an emitter-off frame on both sides")
        if no_colour:
            raise InputError(f"{source}: --pair-target color: no emitter-on frame with depth and colour covering "
                             f"{MIN_VALID_TARGET:.0%} of IR1")
        raise InputError(f"{source}: none of its {triples} emitter on/off frame runs makes a training pair ({drops}); "
                         "record in a lit room and move slowly")
    dropped = triples - usable
    if dropped:
        print(f"{source}: {usable} on/off pairs, {dropped} runs dropped ({drops}"
              f"{f', {no_colour} without a colour target' if no_colour else ''})", file=sys.stderr)
    return streams


def training_pair_streams(frames: Iterable[Frame], rig: Rig, source: str, name: str, options: PairOptions,
                          every: int = 1) -> list[list[TrainingPair]]:
    """The training pairs of one recording, as lists of consecutive pairs of one input kind each, every
    `every`-th usable one kept: on/off pairs where the recording alternates (or the options need them), the
    colour-warp pairs of datasets.pairs otherwise. `source` names the recording in errors; `name` seeds the noise."""
    alternating, frames = peek_alternating(frames)
    if options.needs_off_frames and not alternating:
        flag = "--pair-target off" if options.target == "off" else f"--pair-input {options.input}"
        raise InputError(f"{source}: {flag} needs emitter-off frames, and none of its first {PEEK_FRAMES} has its "
                         "emitter off (record in the emitter on/off mode: docs/denoiser-pairs.md)")
    if alternating and (options.target != "color" or options.input != "lit"):
        return _onoff_pairs(frames, rig, source, name, options, every)
    return [list(pairs_from_frames(frames, rig, every))]
