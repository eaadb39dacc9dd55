"""Synchronising a recording's streams on IR1, with memory bounded by a few frames whatever the bag's length.

An IR frame waits until every partner stream (depth, colour, IR2) has shown a stamp past its tolerance window;
IR stamps must increase, and a run of bad frames is a broken recording rather than a glitch.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterator

from datasets.errors import InputError

if TYPE_CHECKING:
    from datasets.bag_reader import Recording

MAX_BAD_RUN = 5                 # this many unusable IR frames in a row is a broken recording, not a glitch
STALL_NS = 1_000_000_000        # give up waiting for a late depth/colour frame after 1 s of bag time
MAX_PENDING = 64                # IR frames held while waiting for their partners (bounds memory)


@dataclass
class Pending:
    stamp: int
    bag_t: int
    raw: bytes
    partners: dict[str, tuple[int, bytes] | None] = field(default_factory=dict)


class Synchroniser:
    """IR1-master timestamp matching over the bag's message stream, holding only the frames still undecided.

    An IR frame is released once every partner stream has shown a stamp past its tolerance window (or 1 s of bag
    time passed, or the bag ended); it then gets, per partner stream, the nearest frame within the tolerance.
    """

    def __init__(self, recording: Recording, aux: dict[str, str]):
        self.rec = recording
        self.tol = int(round(recording.sync_tolerance * 1e9))
        self.aux = aux
        self.buffers: dict[str, deque[tuple[int, bytes]]] = {role: deque() for role in aux}
        self.newest: dict[str, int] = {}
        self.pending: deque[Pending] = deque()
        self.order = StampOrder(recording)
        self.decode_run = 0  # undecodable IR messages in a row
        self.emitted = 0

    def bad(self, role: str, message: str) -> None:
        if role != "ir":
            self.rec._warn(message)
            return
        self.decode_run += 1
        if self.decode_run >= MAX_BAD_RUN:
            raise InputError(f"{self.rec.path}: {MAX_BAD_RUN} IR frames in a row are unusable; last: {message}")
        self.rec._warn(message)

    def good(self) -> None:
        self.decode_run = 0

    def add_ir(self, stamp: int, bag_t: int, raw: bytes) -> None:
        if self.order.accept(stamp):
            self.pending.append(Pending(stamp, bag_t, raw))

    def add_aux(self, role: str, stamp: int, raw: bytes) -> None:
        buf = self.buffers[role]
        buf.append((stamp, raw))
        self.newest[role] = max(self.newest.get(role, stamp), stamp)
        while len(buf) > MAX_PENDING or (buf and buf[0][0] < self.newest[role] - STALL_NS):
            buf.popleft()

    def ready(self, bag_now: int | None) -> Iterator[Pending]:
        """Release decided IR frames; bag_now None means the bag has ended (release everything)."""
        while self.pending:
            head = self.pending[0]
            if bag_now is not None and len(self.pending) <= MAX_PENDING:
                waiting = any(self.newest.get(role, -1) <= head.stamp + self.tol for role in self.aux)
                stalled = bag_now - head.bag_t > STALL_NS
                if (waiting and not stalled) or bag_now <= head.bag_t:
                    return
            self.pending.popleft()
            for role, buf in self.buffers.items():
                head.partners[role] = self._nearest(buf, head.stamp)
                while buf and buf[0][0] < head.stamp - self.tol:
                    buf.popleft()
            yield head

    def _nearest(self, buf: deque[tuple[int, bytes]], stamp: int) -> tuple[int, bytes] | None:
        best = None
        for s, raw in buf:
            d = abs(s - stamp)
            if d <= self.tol and (best is None or d < abs(best[0] - stamp)):
                best = (s, raw)
        return best


class StampOrder:
    """IR stamps must increase: a repeated or backward stamp is skipped with a warning, MAX_BAD_RUN in a row is an
    InputError (a clock reset or concatenated recordings, not a glitch); long gaps are reported as dropped frames."""

    def __init__(self, recording: Recording):
        self.rec = recording
        self.last: int | None = None
        self.run = 0
        self.skipped = 0
        self.gaps: deque[int] = deque(maxlen=31)

    def accept(self, stamp: int) -> bool:
        topic = self.rec.layout.ir.image
        if self.last is not None and stamp <= self.last:
            kind = "duplicated" if stamp == self.last else "out-of-order"
            message = (f"{self.rec.path}: {topic}: {kind} timestamp {stamp / 1e9:.6f} s "
                       f"(previous {self.last / 1e9:.6f} s)")
            self.run += 1
            self.skipped += 1
            if self.run >= MAX_BAD_RUN:
                raise InputError(f"{message}: {MAX_BAD_RUN} IR frames in a row out of order or duplicated")
            self.rec._warn(f"{message}; frame skipped")
            return False
        self.run = 0
        if self.last is not None:
            gap = stamp - self.last
            period = sorted(self.gaps)[len(self.gaps) // 2] if len(self.gaps) >= 5 else None
            if period and gap > 1.8 * period:
                self.rec._warn(f"{self.rec.path}: {topic}: about {round(gap / period) - 1} IR frame(s) dropped "
                               f"before t={stamp / 1e9:.6f} s (gap {gap / 1e6:.1f} ms)")
            else:
                self.gaps.append(gap)
        self.last = stamp
        return True
