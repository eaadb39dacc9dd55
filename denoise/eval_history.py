"""The frames before a scored one, and a denoiser fed them as `slam run` feeds it (`slam eval-denoise --history`).

Why: a method that fuses frames (`uses_depth`: ir-fusion, clear-ir-fusion) produces in `slam run` an image built
from the frames before it, registered by depth odometry on the D455's aligned depth. Scored on a still frame alone
it is another method: ir-fusion fills one frame's dots, clear-ir-fusion falls back to the paper's one-frame network.
So each scored frame carries the frames that led to it along its own path, with the stereo depth a D455 gives (never
the simulator's true depth), and a depth-using method is reset and fed them in order before the scored frame.
One-frame methods never see them. The simulator's truth stays for scoring only.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from denoise.base import Denoiser

DEFAULT_HISTORY = 8  # ir-fusion's FRAMES: its sample history is full on the scored frame
DEFAULT_DECIMATE = 6  # 30 fps / 6 = 5 fps: the quick bench's rate, at which ir-fusion's CARRY was tuned


@dataclass
class View:
    """One frame as `slam run` hands it to a denoiser: IR1 (H×W uint8), the aligned stereo depth (H×W uint16 in
    the rig's depth units, 0 = none) and its stamp (s)."""

    ir: np.ndarray
    depth: np.ndarray
    t: float


@dataclass
class HistoryClock:
    """Seconds spent on the history: rendering (or reading) it, and feeding it to each depth-using method."""

    render_s: float = 0.0
    feed_s: dict[str, float] = field(default_factory=dict)


def history_indices(i: int, history: int, every: int) -> list[int]:
    """Indices of the up to `history` frames before frame i of its path, `every` path frames apart, oldest first
    (fewer near the path's start, where a recording would have started too)."""
    return [j for j in range(i - every * history, i, every) if j >= 0]


def fed_output(method: Denoiser, views: list[View], rig, clock: HistoryClock | None = None) -> np.ndarray:
    """The method's output on the last of `views` after it was reset and fed the ones before it in order, each with
    its depth (metres), IR1's camera and stamp, as `slam run` calls it."""
    method.reset()
    t0 = time.perf_counter()
    for k, view in enumerate(views):
        if k == len(views) - 1 and clock is not None:
            clock.feed_s[method.name] = clock.feed_s.get(method.name, 0.0) + time.perf_counter() - t0
        out = method.denoise_view(view.ir, view.depth.astype(np.float32) * np.float32(rig.depth_scale), rig.ir1,
                                  view.t)
    return out


def fed_call(method: Denoiser, view: View, rig, size: tuple[int, int], interval_s: float = 0.2):
    """A zero-argument call that feeds `view` (resized to `size`, depth by nearest neighbour) to the method as the
    next frame of a recording, its stamp `interval_s` on: its latency as `slam run` sees it, the fusion included."""
    import cv2

    scale = size[0] / view.ir.shape[1]
    ir = view.ir if scale == 1.0 else cv2.resize(view.ir, size, interpolation=cv2.INTER_LINEAR)
    depth = view.depth if scale == 1.0 else cv2.resize(view.depth, size, interpolation=cv2.INTER_NEAREST)
    depth_m, camera = depth.astype(np.float32) * np.float32(rig.depth_scale), rig.ir1.scaled(scale)
    stamps = iter(np.arange(1_000_000) * interval_s)
    method.reset()
    return lambda: method.denoise_view(ir, depth_m, camera, float(next(stamps)))
