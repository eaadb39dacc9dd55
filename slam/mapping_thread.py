"""Local mapping and loop closure of a new keyframe beside the tracker (ORB-SLAM's LocalMapping and LoopClosing
threads), joined before the next frame touches the map.

A mixin of slam.system.Slam. The tracker makes the keyframe (its pose, observations and depth points) itself, then
hands the rest (cull, triangulate, fuse, local BA, loop closure) to a thread and returns the frame's result at once,
while the next frame is read, preprocessed and extracted and its map-free work (depth pyramid, keypoint depths)
is done. The map has one writer at a time and the join is at a fixed point of the sequence (the next frame's first
look at the map), so the trajectory is the one the inline code gives, byte for byte: only when the work happens
changes. Mapping inline (`concurrent=False`) is the plain loop.
"""
from __future__ import annotations

import threading
import time
from array import array
from collections.abc import Callable


class _Job:
    """One call in its own thread; `join()` returns what it returned, or raises what it raised."""

    def __init__(self, work: Callable[[], dict[str, float]]):
        self._work, self._result, self._error = work, None, None
        self._thread = threading.Thread(target=self._run, daemon=True, name="slam-mapping")
        self._thread.start()

    def _run(self) -> None:
        try:
            self._result = self._work()
        except BaseException as error:  # noqa: BLE001 - raised again in the tracker's thread by join()
            self._error = error

    def join(self) -> dict[str, float]:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._result


class ConcurrentMapping:
    """Runs a keyframe's mapping job inline or in a thread, and keeps its latencies for the run report."""

    def _init_mapping(self, concurrent: bool) -> None:
        self.concurrent_mapping = concurrent
        self._pending: _Job | None = None
        self._mapping_ms: dict[str, float] = {}

    def _map_keyframe(self, work: Callable[[], dict[str, float]]) -> None:
        """`work()` maps the keyframe just inserted and returns its stage latencies (ms)."""
        if self.concurrent_mapping:
            self._pending = _Job(work)
        else:
            self._mapped(work())

    def _join_mapping(self) -> None:
        """Wait for the keyframe being mapped, if any: what follows reads the map."""
        if self._pending is None:
            return
        job, self._pending = self._pending, None
        t0 = time.perf_counter()
        latency = job.join()
        self._mapped({**latency, "mapping_wait": (time.perf_counter() - t0) * 1e3})

    def _mapped(self, latency: dict[str, float]) -> None:
        for stage, ms in latency.items():
            self._latency.setdefault(stage, array("d")).append(ms)
            self._mapping_ms[stage] = self._mapping_ms.get(stage, 0.0) + ms

    def pop_mapping_latency(self) -> dict[str, float]:
        """ms by stage of the keyframe mapping finished since the last call (the tracker's waits for it as
        mapping_wait); a frame's TrackingResult has only the tracker's own stages."""
        done, self._mapping_ms = self._mapping_ms, {}
        return done
