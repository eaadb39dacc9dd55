"""Dot statistics of an emitter-on IR frame, measured the way DESIGN.md measured the real ones: white top-hat 9×9,
threshold 20 grey levels, connected blobs of 2–80 px. Used to calibrate the simulator against real frames."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

TOPHAT_KERNEL = 9
TOPHAT_THRESHOLD = 20
BLOB_AREA_RANGE = (2, 80)


@dataclass(frozen=True)
class DotStats:
    """count_per_640x480: dots per 640×480 of image area; nn_spacing_px: median nearest-neighbour distance;
    median_area_px: median blob area; contrast_p90: 90th percentile of the blobs' peak top-hat response."""

    count_per_640x480: float
    nn_spacing_px: float
    median_area_px: float
    contrast_p90: float


def measure_dots(ir: np.ndarray) -> DotStats:
    """Statistics of the bright dots in an H×W uint8 IR image."""
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (TOPHAT_KERNEL, TOPHAT_KERNEL))
    tophat = cv2.morphologyEx(ir, cv2.MORPH_TOPHAT, kernel)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats((tophat > TOPHAT_THRESHOLD).astype(np.uint8), 8)
    area = stats[1:, cv2.CC_STAT_AREA]
    keep = (area >= BLOB_AREA_RANGE[0]) & (area <= BLOB_AREA_RANGE[1])
    count = int(keep.sum())
    scale = 640 * 480 / ir.size
    if count < 2:
        return DotStats(count * scale, float("nan"), float("nan"), float("nan"))
    peak = np.zeros(n, np.float64)
    np.maximum.at(peak, labels.ravel(), tophat.ravel())
    centres = centroids[1:][keep].astype(np.float32)
    nn = np.empty(count, np.float32)
    for start in range(0, count, 1024):  # blockwise all-pairs distances: no KD-tree dependency
        block = centres[start:start + 1024]
        d2 = ((block[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
        d2[np.arange(len(block)), np.arange(start, start + len(block))] = np.inf
        nn[start:start + len(block)] = np.sqrt(d2.min(1))
    return DotStats(count * scale, float(np.median(nn)), float(np.median(area[keep])),
                    float(np.percentile(peak[1:][keep], 90)))
