"""Points followed from one frame into the next by pyramidal Lucas-Kanade, beside the descriptors: the map points
the last frame saw (2-D-3-D matches for the pose) and a keyframe's keypoints that have no map point yet (2-D-2-D
matches to triangulate them from once a later keyframe sees them under enough parallax).

On denoised dark IR the scene lives in a few grey levels, and ORB's binary tests on such low-contrast patches are
mostly noise: between consecutive CLEAR-IR frames of quick-bench SQ1 ELL a third of the descriptor matches are true
(43 of 118, median), while Lucas-Kanade on the frame at half size over a 21 px window (42 px of the frame), which
integrates the gradients of the whole window, follows its 300 strongest keypoints to within 3 px of their true
position 73 times of 110 (median; 107 of 150 on SQ1 LL), in 4 ms. Points
triangulated from descriptor matches along epipolar lines on such frames were mostly wrong, and wrong ones that pass
the parallax test lie too near: each keyframe's new points pulled the monocular map in, and the next poses moved
less, until the map had shrunk fifty-fold within ten keyframes. Tracks that keep their pixel (moving slower than
fixed_pattern_px per fixed_pattern_interval_s, slam/frame_timing.py) are dropped: the projector's residue rides with
the camera.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PointTracks:
    """Map points seen in one frame: N×2 float pixel positions there and their point ids."""

    uv: np.ndarray
    point_ids: np.ndarray

    def __len__(self) -> int:
        return len(self.point_ids)

    def subset(self, index: np.ndarray) -> PointTracks:
        return PointTracks(self.uv[index], self.point_ids[index])

    @staticmethod
    def empty() -> PointTracks:
        return PointTracks(np.zeros((0, 2)), np.zeros(0, np.int64))


@dataclass(frozen=True)
class Candidates:
    """Keypoints of keyframes with no map point yet: N×2 positions in the last frame, the keyframe each started in
    and its keypoint index there."""

    uv: np.ndarray
    kf_id: np.ndarray
    keypoint: np.ndarray

    def __len__(self) -> int:
        return len(self.kf_id)

    def subset(self, index: np.ndarray) -> Candidates:
        return Candidates(self.uv[index], self.kf_id[index], self.keypoint[index])

    @staticmethod
    def empty() -> Candidates:
        return Candidates(np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0, np.int64))


def spread_subset(uv: np.ndarray, priority: np.ndarray, limit: int, image_size: tuple[int, int],
                  grid: tuple[int, int] = (16, 12)) -> np.ndarray:
    """Sorted indices of at most `limit` of the N×2 pixels, spread over the image: each cell of a `grid` (columns,
    rows) gives its points in descending `priority`, one round of cells at a time (ties keep the given order)."""
    if len(uv) <= limit:
        return np.arange(len(uv))
    cols = np.clip((uv[:, 0] * grid[0] / image_size[0]).astype(np.int64), 0, grid[0] - 1)
    rows = np.clip((uv[:, 1] * grid[1] / image_size[1]).astype(np.int64), 0, grid[1] - 1)
    cell = rows * grid[0] + cols
    order = np.lexsort((-priority, cell))  # by cell, best first within it
    first = np.flatnonzero(np.r_[True, cell[order][1:] != cell[order][:-1]])
    rank = np.empty(len(uv), np.int64)
    rank[order] = np.arange(len(uv)) - np.repeat(first, np.diff(np.r_[first, len(uv)]))
    return np.sort(np.lexsort((-priority, rank))[:limit])


def follow(previous: np.ndarray, current: np.ndarray, uv: np.ndarray, window: int, levels: int,
           max_forward_backward_px: float, min_motion_px: float, image_scale: float = 1.0,
           ) -> tuple[np.ndarray, np.ndarray]:
    """N×2 pixels moved from the `previous` uint8 image into `current` (pyramidal LK, Bouguet 2001) and which to
    keep: tracking back lands within `max_forward_backward_px` of the start (forward-backward error, Kalal et al.
    2010), the point stays inside the image and moved at least `min_motion_px`. The images may be `image_scale`
    times the size the pixels and thresholds are given at."""
    if not len(uv):
        return np.zeros((0, 2)), np.zeros(0, bool)
    p0 = ((uv + 0.5) * image_scale - 0.5).astype(np.float32).reshape(-1, 1, 2)
    size, criteria = (window, window), (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    p1, ok1, _ = cv2.calcOpticalFlowPyrLK(previous, current, p0, None, winSize=size, maxLevel=levels,
                                          criteria=criteria)
    back, ok2, _ = cv2.calcOpticalFlowPyrLK(current, previous, p1, None, winSize=size, maxLevel=levels,
                                            criteria=criteria)
    moved = (p1.reshape(-1, 2).astype(np.float64) + 0.5) / image_scale - 0.5
    back = (back.reshape(-1, 2).astype(np.float64) + 0.5) / image_scale - 0.5
    h, w = np.array(current.shape[:2]) / image_scale
    keep = ((ok1.ravel() == 1) & (ok2.ravel() == 1)
            & (np.linalg.norm(back - uv, axis=1) <= max_forward_backward_px)
            & (moved[:, 0] >= 0) & (moved[:, 1] >= 0) & (moved[:, 0] <= w - 1) & (moved[:, 1] <= h - 1)
            & (np.linalg.norm(moved - uv, axis=1) >= min_motion_px))
    return moved, keep
