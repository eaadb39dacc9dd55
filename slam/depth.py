"""Metric depth at keypoints from a depth image aligned to IR1 (uint16 in depth units, 0 = no data)."""
from __future__ import annotations

import numpy as np

from datasets.errors import InputError


def depth_at_keypoints(depth: np.ndarray, keypoints: np.ndarray, depth_scale: float, min_depth: float,
                       max_depth: float) -> np.ndarray:
    """Depth in metres at each keypoint's nearest pixel; 0 where missing or outside [min_depth, max_depth]."""
    if depth.ndim != 2 or depth.dtype != np.uint16:
        raise InputError(f"depth image must be H×W uint16 aligned to IR1, got {depth.dtype} {depth.shape}")
    h, w = depth.shape
    col = np.clip(np.rint(keypoints[:, 0]).astype(np.int64), 0, w - 1)
    row = np.clip(np.rint(keypoints[:, 1]).astype(np.int64), 0, h - 1)
    z = depth[row, col].astype(np.float64) * depth_scale
    return np.where((z >= min_depth) & (z <= max_depth), z, 0.0)
