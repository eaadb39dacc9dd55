"""What the torch extractors share: the device option, batching of same-sized images, the image tensor."""
from __future__ import annotations

import abc
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import torch

from datasets.errors import InputError
from frontend.base import Extractor, ExtractorOptions, stretch_contrast
from frontend.features import Features


def resolve_device(owner: str, name: str) -> torch.device:
    """A torch device from a user's string, or InputError when it is malformed or not present on this machine."""
    try:
        device = torch.device(name)
    except RuntimeError:
        raise InputError(f"{owner}: {name!r} is not a torch device (cpu, cuda, cuda:1, ...)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"{owner}: device {name!r} asked for but no CUDA device is available")
    return device


@dataclass(frozen=True)
class NetworkOptions(ExtractorOptions):
    """device: where the network runs; max_batch: same-sized images run together, at most this many at once;
    stretch_percentiles: (low, high) grey-level percentiles stretched to 0-255 before the network (None: as given)."""

    device: str = "cpu"
    max_batch: int = 8
    stretch_percentiles: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        p = self.stretch_percentiles
        if p is not None and not (len(p) == 2 and 0 <= p[0] < p[1] <= 100):
            raise InputError(f"stretch_percentiles must be (low, high) with 0 <= low < high <= 100, got {p!r}")


class NetworkExtractor(Extractor):
    """An extractor around a torch network: subclasses set `self.device` and implement `_extract_same_size`."""

    Options = NetworkOptions
    device: torch.device

    def _extract_checked(self, images: list[np.ndarray]) -> list[Features]:
        by_shape: dict[tuple[int, int], list[int]] = defaultdict(list)
        for i, im in enumerate(images):
            by_shape[im.shape].append(i)
        results: list[Features | None] = [None] * len(images)
        step = max(1, self.options.max_batch)
        for indices in by_shape.values():
            for start in range(0, len(indices), step):
                chunk = indices[start:start + step]
                for i, feats in zip(chunk, self._extract_same_size([images[i] for i in chunk])):
                    results[i] = feats
        return results  # type: ignore[return-value]

    def _batch(self, images: list[np.ndarray]) -> torch.Tensor:
        """(B,1,H,W) float32 in [0,1] on the network's device, contrast-stretched if the options say so."""
        if self.options.stretch_percentiles is not None:
            images = [stretch_contrast(im, self.options.stretch_percentiles) for im in images]
        return torch.from_numpy(np.stack(images)[:, None]).to(self.device, torch.float32) / 255.0

    @abc.abstractmethod
    def _extract_same_size(self, images: list[np.ndarray]) -> list[Features]:
        """Features of a batch of same-sized images."""
