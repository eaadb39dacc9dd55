"""A chain of stages over a stream of items, run one thread a stage with bounded queues between them, or inline.

`slam run` overlaps reading and decoding, preprocessing and extraction this way (torch, onnxruntime and OpenCV
release the GIL while they work). Each stage is one thread taking items in order from one FIFO queue, so the items
come out in the order they went in and a stateful stage (a multi-frame denoiser) sees the sequence it would see in a
plain loop: threading changes when the work is done, never what it computes. `threaded=False` runs the same stage
functions one after another in the consumer's loop (`slam run --serial`).

Offline the queues block when full, so every item is processed; a live camera instead drops the oldest waiting
item (`drop_oldest`), so the stages always work on the newest frame, and counts what it dropped. An exception in a
stage (KeyboardInterrupt included) stops the source and reaches the consumer as itself; `close()` (or leaving the
`with`) stops every thread, so an interrupted run can still write what it computed.
"""
from __future__ import annotations

import queue
import threading
import time
from array import array
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

POLL_S = 0.05  # how often a blocked thread looks at the stop flag
_END = object()  # the source ran out


@dataclass(frozen=True)
class Stage:
    """A named step: `work(item)` returns the item for the next stage, or None to drop it (a frame with no image)."""

    name: str
    work: Callable[[Any], Any]


@dataclass
class StageTimes:
    """Per item, ms: the stage's own work, and how long it waited for its input (starved by the stage before).
    Packed doubles (8 bytes a sample, a list's float 32): a long run keeps every item's sample."""

    work_ms: array = field(default_factory=lambda: array("d"))
    wait_ms: array = field(default_factory=lambda: array("d"))


class _Failure:
    """An exception raised in a stage thread, passed down the queues to the consumer."""

    def __init__(self, error: BaseException):
        self.error = error


class _Queue:
    """A bounded FIFO between two stages; with `drop_oldest` a put into a full queue evicts the oldest item."""

    def __init__(self, capacity: int, drop_oldest: bool, stop: threading.Event):
        self._q: queue.Queue = queue.Queue(capacity)
        self.drop_oldest, self.stop, self.dropped = drop_oldest, stop, 0

    def put(self, item, control: bool = False) -> bool:
        """False when the chain was stopped before the item found room. Control items (end, failure) never drop."""
        while not self.stop.is_set():
            try:
                if self.drop_oldest and not control:  # control items come last, so the oldest is data
                    self._q.put_nowait(item)
                else:
                    self._q.put(item, timeout=POLL_S)
                return True
            except queue.Full:
                if self.drop_oldest and not control:
                    try:
                        self._q.get_nowait()
                        self.dropped += 1
                    except queue.Empty:
                        pass
        return False

    def get(self):
        """The next item, or _END when the chain was stopped."""
        while not self.stop.is_set():
            try:
                return self._q.get(timeout=POLL_S)
            except queue.Empty:
                continue
        return _END


class StageChain:
    """`for out in StageChain(source, stages)`: each source item through every stage, in order.

    `times[name]` holds each stage's per-item work and input wait ('source' is the iteration of `source` itself),
    `consumer_wait_ms` the loop's own wait for each output (threaded only); `dropped` counts the items a drop_oldest chain evicted from its queues.
    """

    def __init__(self, source: Iterable, stages: list[Stage], *, threaded: bool = True, capacity: int = 2,
                 drop_oldest: bool = False):
        self.source, self.stages, self.threaded = source, stages, threaded
        self.capacity, self.drop_oldest = capacity, drop_oldest
        self.times = {name: StageTimes() for name in ["source"] + [s.name for s in stages]}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._queues: list[_Queue] = []
        self.consumer_wait_ms = array("d")  # how long the loop over the chain waited for each item

    @property
    def dropped(self) -> int:
        return sum(q.dropped for q in self._queues)

    def __iter__(self) -> Iterator:
        return self._threaded() if self.threaded else self._inline()

    def _inline(self) -> Iterator:
        it = iter(self.source)
        while True:
            t0 = time.perf_counter()
            item = next(it, _END)
            self.times["source"].work_ms.append((time.perf_counter() - t0) * 1e3)
            if item is _END:
                return
            for stage in self.stages:
                t0 = time.perf_counter()
                item = stage.work(item)
                self.times[stage.name].work_ms.append((time.perf_counter() - t0) * 1e3)
                if item is None:
                    break
            if item is not None:
                yield item

    def _threaded(self) -> Iterator:
        self._queues = [_Queue(self.capacity, self.drop_oldest, self._stop) for _ in range(len(self.stages) + 1)]
        self._start(self._feed, self._queues[0])
        for stage, inbox, outbox in zip(self.stages, self._queues, self._queues[1:]):
            self._start(self._serve, stage, inbox, outbox)
        last = self._queues[-1]
        while True:
            t0 = time.perf_counter()
            item = last.get()
            self.consumer_wait_ms.append((time.perf_counter() - t0) * 1e3)
            if item is _END:
                return
            if isinstance(item, _Failure):
                raise item.error
            yield item

    def _start(self, target, *args) -> None:
        thread = threading.Thread(target=target, args=args, daemon=True, name=f"stage-{len(self._threads)}")
        self._threads.append(thread)
        thread.start()

    def _feed(self, outbox: _Queue) -> None:
        times = self.times["source"]
        try:
            it = iter(self.source)
            while not self._stop.is_set():
                t0 = time.perf_counter()
                item = next(it, _END)
                times.work_ms.append((time.perf_counter() - t0) * 1e3)
                if item is _END or not outbox.put(item):
                    break
        except BaseException as error:  # noqa: BLE001 - handed to the consumer, which raises it
            outbox.put(_Failure(error), control=True)
            return
        outbox.put(_END, control=True)

    def _serve(self, stage: Stage, inbox: _Queue, outbox: _Queue) -> None:
        times = self.times[stage.name]
        while True:
            t0 = time.perf_counter()
            item = inbox.get()
            t1 = time.perf_counter()
            if item is _END or isinstance(item, _Failure):
                outbox.put(item, control=True)
                return
            times.wait_ms.append((t1 - t0) * 1e3)
            try:
                item = stage.work(item)
            except BaseException as error:  # noqa: BLE001 - handed to the consumer, which raises it
                outbox.put(_Failure(error), control=True)
                return
            times.work_ms.append((time.perf_counter() - t1) * 1e3)
            if item is not None and not outbox.put(item):
                return

    def close(self) -> None:
        """Stop every stage thread and wait for it (a stage mid-item finishes that item first)."""
        self._stop.set()
        for thread in self._threads:
            thread.join()
        self._threads = []

    def __enter__(self) -> "StageChain":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
