"""Thresholds in seconds rather than frames, so one configuration serves every frame rate (issue 28).

Rules first tuned on 5 fps renders counted frames or pixels moved per frame; at 30 Hz a frame is a sixth of the time
and motion, so each is kept per second here, with the value it had at 5 fps (docs/robustness.md "Keyframes at 30 Hz").
"""
from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

# frame stamps are rounded (a 5 fps stream's intervals are 0.2 s give or take a microsecond): an interval counts as
# reached this much before it, far less than a frame at any rate a camera runs
STAMP_TOLERANCE_S = 1e-3

Item = TypeVar("Item")


def reached(elapsed_s: float, interval_s: float) -> bool:
    """Whether `elapsed_s` is at least `interval_s`, up to the stamps' rounding."""
    return elapsed_s >= interval_s - STAMP_TOLERANCE_S


def share_of(dt_s: float, interval_s: float) -> float:
    """A per-`interval_s` amount scaled to a frame `dt_s` long: 1 from the interval on (so a stream at that rate or
    slower keeps the amount exactly), dt/interval below it."""
    return 1.0 if reached(dt_s, interval_s) else max(dt_s, 0.0) / interval_s


def weight_over(weight: float, dt_s: float, interval_s: float) -> float:
    """The weight a running mean gives its newest frame, `weight` per `interval_s`, for a frame `dt_s` long: exactly
    `weight` at that interval, 1 - (1 - weight)^(dt/interval) otherwise (the same decay per second at any rate)."""
    if abs(dt_s - interval_s) <= STAMP_TOLERANCE_S:
        return weight
    return 1.0 - (1.0 - weight) ** (max(dt_s, 0.0) / interval_s)


class RecentFrames(Generic[Item]):
    """What the last frames left (their features), to compare a frame with the newest one at least `interval_s`
    older: the frame before at 5 fps, six back at 30 Hz. Until a frame is that old, the oldest kept."""

    def __init__(self, interval_s: float):
        self.interval_s = interval_s
        self._frames: deque[tuple[float, Item]] = deque()

    def add(self, t: float, item: Item) -> None:
        self._frames.append((t, item))
        while len(self._frames) > 1 and reached(t - self._frames[1][0], self.interval_s):
            self._frames.popleft()  # the next one is already old enough for this frame and every later one

    def before(self, t: float) -> Item | None:
        """The newest frame at least the interval before `t` (else the oldest), or None before any frame."""
        found = None
        for stamp, item in self._frames:
            if found is not None and not reached(t - stamp, self.interval_s):
                break
            found = item
        return found
