"""The one extractor interface: a grey uint8 image in, Features out, with the same options for every method."""
from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar, Sequence

import cv2
import numpy as np

from datasets.errors import InputError
from frontend.features import Features


@dataclass(frozen=True)
class ExtractorOptions:
    """Detection options every extractor honours; extractors subclass this to add their own.

    top_k: keep at most this many keypoints, strongest first (0: keep all).
    nms_radius: a keypoint must be the maximum of its (2r+1)×(2r+1) window (0: no suppression).
    detection_threshold: minimum score, in the extractor's own score units.
    border: drop keypoints closer than this many pixels to the image edge.
    """

    top_k: int = 1000
    nms_radius: int = 4
    detection_threshold: float = 0.005
    border: int = 4

    @classmethod
    def from_kwargs(cls, owner: str, kwargs: dict[str, Any]) -> ExtractorOptions:
        """Options from keyword arguments (CLI flags end up here): unknown names and bad values are user errors."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise InputError(f"{owner}: unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        options = cls(**kwargs)
        for name in ("top_k", "nms_radius", "border"):
            value = getattr(options, name)
            if not isinstance(value, (int, np.integer)) or value < 0:
                raise InputError(f"{owner}: option {name} must be a non-negative integer, got {value!r}")
        return options


def check_grey_image(image: np.ndarray) -> np.ndarray:
    """Extractors take what the readers produce: a 2-D uint8 IR image."""
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
        desc = f"{image.dtype} array of shape {image.shape}" if isinstance(image, np.ndarray) else type(image).__name__
        raise ValueError(f"expected a grey H×W uint8 image, got a {desc}")
    return image


def grey_percentiles(image: np.ndarray, percentiles: tuple[float, float]) -> np.ndarray:
    """np.percentile of a uint8 image (linear interpolation, the same values) from its histogram: 40× faster at
    640×480, where sorting 307 200 pixels took longer than the extraction it prepares."""
    cdf = np.cumsum(np.bincount(image.ravel(), minlength=256))
    rank = (image.size - 1) * np.asarray(percentiles, np.float64) / 100.0
    below = np.floor(rank)
    value_at = np.searchsorted(cdf, np.stack([below, below + 1]), side="right").clip(max=255)  # sorted[k]
    return value_at[0] + (rank - below) * (value_at[1] - value_at[0])


def stretch_contrast(image: np.ndarray, percentiles: tuple[float, float]) -> np.ndarray:
    """`image` with its `percentiles` (low, high) mapped to 0 and 255 (unchanged when it is flat): denoised IR from a
    dark room carries its structure in a few grey levels (std ~7), which detectors made for full contrast miss."""
    lo, hi = grey_percentiles(image, percentiles)
    if hi - lo < 1:
        return image
    lut = np.clip((np.arange(256, dtype=np.float32) - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)
    return cv2.LUT(image, lut)


class Extractor(abc.ABC):
    """Keypoint detector + descriptor. Subclasses set `name`, `binary`, `descriptor_dim`, `Options`."""

    name: ClassVar[str]
    binary: ClassVar[bool]
    descriptor_dim: int
    Options: ClassVar[type[ExtractorOptions]] = ExtractorOptions

    def __init__(self, **options: Any) -> None:
        self.options = self.Options.from_kwargs(self.name, options)

    def extract(self, image: np.ndarray) -> Features:
        """Features of one grey uint8 image."""
        return self.extract_batch([image])[0]

    def extract_batch(self, images: Sequence[np.ndarray]) -> list[Features]:
        """Features of several images; networks run same-sized images as one batch."""
        images = [check_grey_image(im) for im in images]
        if not images:
            return []
        return self._extract_checked(images)

    @abc.abstractmethod
    def _extract_checked(self, images: list[np.ndarray]) -> list[Features]:
        """Extraction on validated, non-empty input."""

    def _border_mask(self, keypoints: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
        """True for keypoints at least `border` pixels inside the image."""
        w, h = image_size
        b = self.options.border
        x, y = keypoints[:, 0], keypoints[:, 1]
        return (x >= b) & (y >= b) & (x <= w - 1 - b) & (y <= h - 1 - b)
