"""Descriptor matching: mutual nearest neighbours with Lowe's ratio test, Hamming for binary, guided by predictions.

Everything works on whole distance matrices (torch for float descriptors, numpy bit counts for binary ones), so
the cost is a few matrix operations, never a Python loop over keypoints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from frontend.features import Features

_HAMMING_CHUNK = 1 << 22  # uint64 words per XOR block: bounds memory for large keypoint sets


@dataclass
class Matches:
    """Pairs (index0[k], index1[k]) with their descriptor distance (L2, or Hamming bits for binary descriptors)."""

    index0: np.ndarray
    index1: np.ndarray
    distance: np.ndarray

    def __len__(self) -> int:
        return len(self.index0)

    @staticmethod
    def empty() -> Matches:
        return Matches(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32))


def l2_distances(desc0: np.ndarray | torch.Tensor, desc1: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(N,M) Euclidean distances between float descriptor rows."""
    a = torch.as_tensor(desc0, dtype=torch.float32)
    b = torch.as_tensor(desc1, dtype=torch.float32)
    sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.t())
    return sq.clamp_min_(0.0).sqrt_()


def hamming_distances(desc0: np.ndarray, desc1: np.ndarray) -> torch.Tensor:
    """(N,M) Hamming distances in bits between packed uint8 descriptor rows (XOR + popcount, in row blocks)."""
    a, b = np.ascontiguousarray(desc0, np.uint8), np.ascontiguousarray(desc1, np.uint8)
    if a.shape[1] % 8 == 0:  # 8 bytes per popcount instead of 1
        a, b = a.view(np.uint64), b.view(np.uint64)
    out = np.empty((len(a), len(b)), np.float32)
    rows = max(1, _HAMMING_CHUNK // max(1, b.size))
    for start in range(0, len(a), rows):
        block = a[start:start + rows, None, :] ^ b[None, :, :]
        out[start:start + rows] = np.bitwise_count(block).sum(axis=2, dtype=np.int32)
    return torch.from_numpy(out)


def descriptor_distances(desc0: np.ndarray, desc1: np.ndarray, binary: bool) -> torch.Tensor:
    return hamming_distances(desc0, desc1) if binary else l2_distances(desc0, desc1)


def select_matches(distance: torch.Tensor, *, ratio: float | None, max_distance: float | None,
                   mutual: bool) -> Matches:
    """Best column per row of an (N,M) distance matrix, kept if it passes the ratio test, cap and mutual check.

    Ratio test (Lowe, IJCV 2004): keep when best < ratio · second best; infinite entries mean "not a candidate".
    """
    n, m = distance.shape
    if n == 0 or m == 0:
        return Matches.empty()
    k = min(2, m)
    values, columns = torch.topk(distance, k, dim=1, largest=False)
    best, j = values[:, 0], columns[:, 0]
    keep = torch.isfinite(best)
    if ratio is not None and k == 2:
        keep &= best < ratio * values[:, 1]
    if max_distance is not None:
        keep &= best <= max_distance
    rows = torch.arange(n)
    if mutual:
        keep &= distance.argmin(dim=0)[j] == rows
    return Matches(rows[keep].numpy().astype(np.int64), j[keep].numpy().astype(np.int64),
                   best[keep].numpy().astype(np.float32))


def match_descriptors(desc0: np.ndarray, desc1: np.ndarray, *, binary: bool, ratio: float | None = 0.8,
                      max_distance: float | None = None, mutual: bool = True) -> Matches:
    """Match two descriptor sets; binary ones by Hamming distance (bits), float ones by L2."""
    return select_matches(descriptor_distances(desc0, desc1, binary), ratio=ratio, max_distance=max_distance,
                          mutual=mutual)


def match_features(features0: Features, features1: Features, *, ratio: float | None = 0.8,
                   max_distance: float | None = None, mutual: bool = True) -> Matches:
    """Match two Features of the same extractor (index0 into features0, index1 into features1)."""
    if features0.binary != features1.binary or features0.dim != features1.dim:
        raise ValueError("match_features: descriptors of different kinds cannot be compared")
    return match_descriptors(features0.descriptors, features1.descriptors, binary=features0.binary, ratio=ratio,
                             max_distance=max_distance, mutual=mutual)


def match_guided(predicted: np.ndarray, reference_descriptors: np.ndarray, features: Features, *,
                 radius: float | np.ndarray, ratio: float | None = 0.8, max_distance: float | None = None,
                 unique: bool = True) -> Matches:
    """Match predicted positions (M×2 pixels, e.g. map points projected with a motion prior) to a frame's keypoints.

    Candidates for prediction i are the keypoints within radius (a scalar or M per-prediction radii) of it; the
    best by descriptor distance wins if it passes the ratio test against the runner-up inside the same radius.
    With `unique`, a keypoint claimed by several predictions goes to the one with the smallest distance.
    index0 indexes the predictions, index1 the features.
    """
    return guided_matches(predicted, reference_descriptors, features.keypoints, features.descriptors,
                          binary=features.binary, radius=radius, ratio=ratio, max_distance=max_distance, unique=unique)


def guided_matches(predicted: np.ndarray, reference_descriptors: np.ndarray, keypoints: np.ndarray,
                   descriptors: np.ndarray, *, binary: bool, radius: float | np.ndarray, ratio: float | None,
                   max_distance: float | None, unique: bool) -> Matches:
    """match_guided on bare arrays: a dense prediction × keypoint distance matrix masked outside the radius."""
    predicted = np.asarray(predicted, np.float32).reshape(-1, 2)
    if len(predicted) == 0 or len(keypoints) == 0:
        return Matches.empty()
    pixel = l2_distances(predicted, np.asarray(keypoints, np.float32))
    limit = torch.as_tensor(np.broadcast_to(np.asarray(radius, np.float32), (len(predicted),)).copy())
    distance = descriptor_distances(reference_descriptors, descriptors, binary)
    distance = distance.masked_fill(pixel > limit[:, None], float("inf"))
    matches = select_matches(distance, ratio=ratio, max_distance=max_distance, mutual=False)
    if unique and len(matches):
        order = np.lexsort((matches.index0, matches.distance))  # by distance, ties by prediction index
        _, first = np.unique(matches.index1[order], return_index=True)
        chosen = np.sort(order[first])
        matches = Matches(matches.index0[chosen], matches.index1[chosen], matches.distance[chosen])
    return matches


@dataclass(frozen=True)
class FrontendMatcher:
    """These matchers behind the tracker's Matcher protocol (slam/matcher.py): M×2 pairs (i_query, i_train).

    Binary descriptors are recognised by dtype uint8. max_distance is L2 for unit float descriptors, max_hamming
    bits for binary ones (the defaults of slam.matcher.NearestNeighbourMatcher, so the two are interchangeable).
    """

    ratio: float = 0.85
    max_distance: float = 1.0
    max_hamming: int = 64

    def _limit(self, binary: bool) -> float:
        return float(self.max_hamming) if binary else self.max_distance

    def match(self, query: np.ndarray, train: np.ndarray) -> np.ndarray:
        binary = query.dtype == np.uint8
        m = match_descriptors(query, train, binary=binary, ratio=self.ratio, max_distance=self._limit(binary))
        return np.stack([m.index0, m.index1], axis=1)

    def match_guided(self, query: np.ndarray, query_xy: np.ndarray, train: np.ndarray, train_xy: np.ndarray,
                     radius: float) -> np.ndarray:
        """Each train descriptor (predicted at train_xy) to its best query keypoint within radius, one-to-one."""
        binary = query.dtype == np.uint8
        m = guided_matches(train_xy, train, query_xy, query, binary=binary, radius=radius, ratio=self.ratio,
                           max_distance=self._limit(binary), unique=True)
        return np.stack([m.index1, m.index0], axis=1)
