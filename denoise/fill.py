"""Filling an image from sparse samples by normalised convolution (Knutsson & Westin 1993): the blurred sum of the
samples' values over the blurred count of samples. `depth_fill` does the same inside depth layers (a joint-bilateral
fill on a coarse grid over log depth, after Chen, Paris & Durand 2007), so a fill does not bleed across depth edges:
the projector's dots sample a dark scene about 7 px apart, and a plain fill blurs every edge by that much.
"""
from __future__ import annotations

import cv2
import numpy as np

DEPTH_LAYERS = 16  # layers over the frame's log-depth range
MIN_DEPTH_PIXELS = 100  # fewer pixels with depth: the plain fill


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), sigma)


def gauss_fill(values: np.ndarray, counts: np.ndarray, sigma: float) -> np.ndarray:
    """H×W float32: summed sample values over their counts, each spread by a Gaussian of `sigma` px."""
    return _blur(values, sigma) / np.maximum(_blur(counts, sigma), 1e-6)


def depth_fill(values: np.ndarray, counts: np.ndarray, depth: np.ndarray, sample_depth: np.ndarray, sigma: float,
               layers: int = DEPTH_LAYERS) -> np.ndarray:
    """H×W float32 fill where a sample weighs on the layers about its own log depth (`sample_depth`, 0 = unknown) and
    each pixel reads the layers about its own (`depth`, 0 = none: those pixels take the plain fill)."""
    values, counts = values.astype(np.float32), counts.astype(np.float32)
    plain = gauss_fill(values, counts, sigma)
    valid = depth > 0
    if valid.sum() < MIN_DEPTH_PIXELS:
        return plain
    log_z = np.log(np.where(valid, depth, 1.0)).astype(np.float32)
    lo, hi = np.percentile(log_z[valid], (0.5, 99.5))
    step = max((hi - lo) / (layers - 1), 1e-3)
    known = sample_depth > 0
    pos_s = np.clip((np.log(np.where(known, sample_depth, 1.0)) - lo) / step, 0, layers - 1).astype(np.float32)
    pos_p = np.clip((log_z - lo) / step, 0, layers - 1)
    out = np.zeros_like(plain)
    weight = np.zeros_like(plain)
    for layer in range(layers):
        hat_p = np.maximum(0.0, 1.0 - np.abs(pos_p - layer)) * valid
        if not hat_p.any():
            continue
        hat_s = np.maximum(0.0, 1.0 - np.abs(pos_s - layer)) * known
        den = _blur(counts * hat_s, sigma)
        out += hat_p * _blur(values * hat_s, sigma) / np.maximum(den, 1e-6)
        weight += hat_p * (den > 1e-3)
    return np.where(weight > 0.5, out / np.maximum(weight, 1e-6), plain).astype(np.float32)
