"""OpenCV ORB (Rublee et al. 2011), the classical baseline of ORB-SLAM: FAST corners, Harris scores, 256-bit rBRIEF."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from datasets.errors import InputError
from frontend.base import Extractor, ExtractorOptions, stretch_contrast
from frontend.features import Features


@dataclass(frozen=True)
class OrbOptions(ExtractorOptions):
    """Scores are OpenCV's Harris responses (≈1e-5…1e-3), so the default threshold keeps every FAST corner.

    ORB cannot describe a keypoint closer than its 31-pixel patch allows to the edge; `border` only widens that margin.
    Like ORB-SLAM (iniThFAST 20, minThFAST 7), a frame that keeps fewer than half of top_k corners at fast_threshold
    (counted after the border, threshold and radius suppression) is detected again at min_fast_threshold, after
    stretching its `stretch_percentiles` to 0-255: FAST thresholds are absolute grey levels, and denoised IR from a
    dark room carries its structure in a few grey levels (std ~7). rBRIEF compares pixel pairs, so the stretch leaves
    descriptors (and the shipped vocabulary) valid.
    """

    detection_threshold: float = 0.0
    nms_radius: int = 3
    fast_threshold: int = 20
    min_fast_threshold: int = 7
    n_levels: int = 8
    scale_factor: float = 1.2
    stretch_percentiles: tuple[float, float] = (1.0, 99.0)


class OrbExtractor(Extractor):
    name = "orb"
    binary = True
    descriptor_dim = 32
    Options = OrbOptions

    def __init__(self, weights: None = None, **options: Any) -> None:
        super().__init__(**options)
        if weights is not None:
            raise InputError("orb: takes no weights")
        o = self.options
        # Ask for more than top_k: radius suppression and the threshold below thin them out.
        self._orb, self._orb_low = (
            cv2.ORB_create(nfeatures=max(4 * o.top_k, 500) if o.top_k else 100000, scaleFactor=o.scale_factor,
                           nlevels=o.n_levels, fastThreshold=threshold, scoreType=cv2.ORB_HARRIS_SCORE)
            for threshold in (o.fast_threshold, o.min_fast_threshold))

    def _extract_checked(self, images: list[np.ndarray]) -> list[Features]:
        return [self._extract_one(im) for im in images]

    def _extract_one(self, image: np.ndarray) -> Features:
        h, w = image.shape
        xy, scores, descriptors = self._detect(self._orb, image)
        # decide on what survives border, threshold and suppression: FAST's raw count overstates a frame whose
        # corners cluster (a lit office after clear-ir: 370-690 raw corners, 60-130 survive)
        if self.options.top_k and len(xy) < self.options.top_k // 2:
            stretched = stretch_contrast(image, self.options.stretch_percentiles)
            xy, scores, descriptors = self._detect(self._orb_low, stretched)
        if not len(xy):
            return Features.empty(32, True, (w, h))
        order = np.argsort(-scores, kind="stable")
        if self.options.top_k:
            order = order[: self.options.top_k]
        return Features(xy[order], scores[order], descriptors[order], True, (w, h))

    def _detect(self, orb: cv2.ORB, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keypoints (N×2), scores and descriptors of one ORB pass that survive the border, threshold and NMS."""
        h, w = image.shape
        keypoints, descriptors = orb.detectAndCompute(image, None)
        if descriptors is None or not keypoints:
            return np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((0, 32), np.uint8)
        xy = np.array([k.pt for k in keypoints], np.float32)
        scores = np.array([k.response for k in keypoints], np.float32)
        keep = self._border_mask(xy, (w, h)) & (scores > self.options.detection_threshold)
        keep &= self._radius_maxima(xy, scores, (w, h))
        return xy[keep], scores[keep], descriptors[keep]

    def _radius_maxima(self, xy: np.ndarray, scores: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        """True for keypoints whose score is the maximum within the NMS window (max-filter on a sparse score map)."""
        r = self.options.nms_radius
        if r <= 0:
            return np.ones(len(xy), bool)
        w, h = size
        col = np.clip(np.rint(xy[:, 0]).astype(int), 0, w - 1)
        row = np.clip(np.rint(xy[:, 1]).astype(int), 0, h - 1)
        score_map = np.zeros((h, w), np.float32)
        np.maximum.at(score_map, (row, col), scores)
        local_max = cv2.dilate(score_map, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
        return scores >= local_max[row, col]
