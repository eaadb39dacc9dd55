"""Features: what every extractor returns and the tracker consumes (numpy, so SLAM needs no torch to read it)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Features:
    """Keypoints of one image with their scores and descriptors, strongest first.

    keypoints: N×2 float32 pixels (x right, y down, pixel centres at integers); scores: N float32;
    descriptors: N×D float32 with unit L2 norm, or N×32 uint8 packed bits when `binary` (ORB);
    image_size: (width, height) of the image they came from.
    """

    keypoints: np.ndarray
    scores: np.ndarray
    descriptors: np.ndarray
    binary: bool
    image_size: tuple[int, int]

    def __post_init__(self) -> None:
        n = len(self.keypoints)
        if self.keypoints.shape != (n, 2) or self.scores.shape != (n,) or len(self.descriptors) != n:
            raise ValueError(
                f"Features: inconsistent shapes keypoints {self.keypoints.shape}, scores {self.scores.shape}, "
                f"descriptors {self.descriptors.shape}"
            )

    def __len__(self) -> int:
        return len(self.keypoints)

    @property
    def dim(self) -> int:
        """Descriptor length: floats for float descriptors, bytes for binary ones."""
        return int(self.descriptors.shape[1])

    def subset(self, index: np.ndarray) -> Features:
        """The features selected by an index array or boolean mask, order kept."""
        return Features(self.keypoints[index], self.scores[index], self.descriptors[index], self.binary,
                        self.image_size)

    def appended(self, keypoints: np.ndarray, descriptors: np.ndarray) -> Features:
        """These features followed by more keypoints (score 0, so they stay behind every detected one)."""
        return Features(np.concatenate([self.keypoints, keypoints.astype(np.float32)]),
                        np.concatenate([self.scores, np.zeros(len(keypoints), np.float32)]),
                        np.concatenate([self.descriptors, descriptors.astype(self.descriptors.dtype)]), self.binary,
                        self.image_size)

    @staticmethod
    def empty(dim: int, binary: bool, image_size: tuple[int, int]) -> Features:
        dtype = np.uint8 if binary else np.float32
        return Features(np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((0, dim), dtype), binary,
                        image_size)
