"""What the SLAM system reports: per-frame tracking results, loop-closure records and run statistics."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class TrackingState(enum.Enum):
    NOT_INITIALISED = "not_initialised"
    OK = "ok"
    LOST = "lost"


@dataclass
class TrackingResult:
    """One frame's outcome. `T_world_cam` is None unless the state is OK; latencies are per stage, in ms."""

    t: float
    T_world_cam: np.ndarray | None
    state: TrackingState
    n_matches: int
    n_inliers: int
    is_keyframe: bool
    relocalised: bool = False
    initialised: bool = False
    reinitialised: bool = False  # mapping restarted after a loss that relocalisation could not recover
    loop_closed: bool | None = False  # None: the keyframe's mapping still runs beside the tracker
    latency_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class LoopClosure:
    """A verified loop candidate: keyframe ids (query, match), the Sim(3)/SE(3) `T_match_query` found by geometric
    verification, its inlier count, and whether the robust pose-graph optimisation kept it (false loops are
    rejected there). `external` marks constraints added through `Slam.add_loop_constraint`."""

    query_kf: int
    match_kf: int
    T_match_query: np.ndarray
    n_inliers: int
    accepted: bool
    external: bool = False


@dataclass
class StageLatency:
    mean_ms: float
    p95_ms: float
    max_ms: float
    n: int


@dataclass
class SlamStats:
    n_frames: int
    n_tracked: int
    n_lost: int
    n_relocalisations: int
    n_reinitialisations: int
    n_keyframes: int
    n_map_points: int
    n_loops_accepted: int
    n_loops_rejected: int
    initialised_at: float | None
    latency: dict[str, StageLatency]
    n_depth_posed: int = 0  # tracked frames whose pose came from depth odometry (RGB-D)
    n_keyframes_culled: int = 0  # keyframes taken out as redundant (n_keyframes counts those left)
