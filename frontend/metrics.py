"""Detector quality against known corners: precision and recall within a pixel distance (vectorised)."""
from __future__ import annotations

import numpy as np


def detection_precision_recall(predicted: np.ndarray, truth: np.ndarray, distance: float = 3.0) -> tuple[float, float]:
    """Precision: share of predictions within `distance` px of a true corner; recall: share of corners found.

    An empty prediction has precision 1 (it claims nothing wrong), an empty truth recall 1.
    """
    predicted = np.asarray(predicted, np.float64).reshape(-1, 2)
    truth = np.asarray(truth, np.float64).reshape(-1, 2)
    if len(predicted) == 0 or len(truth) == 0:
        return (1.0 if len(predicted) == 0 else 0.0), (1.0 if len(truth) == 0 else 0.0)
    d = np.linalg.norm(predicted[:, None, :] - truth[None, :, :], axis=2)
    close = d <= distance
    return float(close.any(axis=1).mean()), float(close.any(axis=0).mean())
