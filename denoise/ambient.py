"""Whether an IR frame is lit by ambient light or by the projector alone, read off the frame itself.

The median of the frame's grey opening (the dots opened away: what ambient light shows between them) over the 99th
percentile of what the opening removed (the dots' height). On the reserved rooms' renders it is 1.6-4.9 lit, 0.08-0.18
at LL and under 0.02 at ELL (320×240; 640×480 alike), and 1.0-4.3 on the three real lit office frames of shared/realir (at either size)
(docs/denoiser-dark.md "Lit frames go to the paper's network"). `LIT_RATIO` lies between the clusters, in log scale.
"""
from __future__ import annotations

import cv2
import numpy as np

LIT_RATIO = 0.5


def ambient_ratio(ir: np.ndarray) -> float:
    """Median of the grey opening over the 99th percentile of the dots above it (0 in the dark, > 1 when lit). The
    opening's disc is 7 px at 640 px wide (a dot fits in it, the gaps between dots do not), scaled with the width."""
    kernel_px = max(3, round(7 * ir.shape[1] / 640) | 1)
    ir = ir.astype(np.float32)
    opened = cv2.morphologyEx(ir, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel_px,) * 2))
    return float(np.median(opened)) / max(float(np.percentile(ir - opened, 99)), 1.0)


def is_lit(ir: np.ndarray) -> bool:
    """Ambient light fills the frame between the dots: a one-frame denoiser sees the scene whole there."""
    return ambient_ratio(ir) >= LIT_RATIO
