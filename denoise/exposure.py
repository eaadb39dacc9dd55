"""Exposure normalisation of the learned denoisers' input: one gain per frame that brings its mean to a set level.

Why: in the dark the D455's auto-exposure runs out of range, so LL/ELL frames reach the network 5-10× darker than lit
ones (mean ~0.06 against ~0.4), and a network trained on both learned to answer the dark ones with flat grey. One
gain per whole frame (what a viewer does by turning the brightness up) gives it a single input range. The gain is
always taken over the whole frame, in training as at inference, so a training crop is scaled by the gain of its frame.
Nothing but the frame itself is used: it works the same on real D455 bags.
"""
from __future__ import annotations

import numpy as np

MAX_GAIN = 16.0  # an all-black frame stays black instead of amplifying its read noise without limit
CLIP_QUANTILE = 99.5  # models with a classical prior: at most 0.5 % of pixels may clip. A dark frame is mostly black
# between its dots, so a mean-based gain clips the dots themselves (10 % of an ELL frame's pixels at mean 0.35), and
# the dots' brightness is what the prior reconstructs the scene from


def exposure_gain(image: np.ndarray, target_mean: float | None, clip_quantile: float | None = None) -> float:
    """The gain that brings uint8 `image`'s mean intensity (in [0, 1]) to `target_mean`, capped where more than
    100 - `clip_quantile` % of the pixels would clip; 1 when normalisation is off."""
    if target_mean is None:
        return 1.0
    mean = float(np.mean(image, dtype=np.float64)) / 255.0
    gain = min(MAX_GAIN, target_mean / max(mean, target_mean / MAX_GAIN))
    if clip_quantile is not None:
        gain = min(gain, 255.0 / max(float(np.percentile(image, clip_quantile)), 1.0))
    return float(gain)
