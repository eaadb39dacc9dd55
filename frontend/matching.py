"""Descriptor matching: mutual nearest neighbours with Lowe's ratio test, Hamming for binary, guided by predictions.

Two consumers, one module. The evaluation works on whole distance matrices (`match_descriptors`, `match_features`,
`match_guided`: torch, `Matches` with distances). The tracker's `NearestNeighbourMatcher` (the implementation of
slam.matcher.Matcher) returns bare M×2 index pairs and, for guided search, scores only the pairs a radius grid
lets through: at ~1000 keypoints × ~1500 map points, radius 15-40 px, that is 2-6× faster than a masked dense
matrix. Never a Python loop over keypoints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from frontend.features import Features

DENSE_PAIR_SHARE = 1 / 6  # radius_pairs tests every pair when its cells would gather more than this share of them
_PAIR_BLOCK_BYTES = 1 << 18  # descriptor rows gathered per block in pair_distances: the block stays in cache


def as_signed_unit(descriptors: np.ndarray) -> np.ndarray:
    """Float descriptors as they are; packed bits as ±1/√bits vectors, for which ‖a−b‖² = 4·hamming/bits."""
    if descriptors.dtype != np.uint8:
        return np.asarray(descriptors, dtype=np.float32)
    bits = np.unpackbits(descriptors, axis=1).astype(np.float32)
    return (2 * bits - 1) / np.sqrt(bits.shape[1], dtype=np.float32)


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
    """(N,M) Hamming distances in bits between packed uint8 descriptor rows.

    One matrix product of ±1/√bits vectors (hamming = (1 − a·b)·bits/2, exact after rounding): 4× faster than
    XOR + popcount over all pairs.
    """
    half_bits = np.float32(np.asarray(desc0).shape[1] * 4)
    hamming = as_signed_unit(np.asarray(desc0, np.uint8)) @ as_signed_unit(np.asarray(desc1, np.uint8)).T
    hamming *= -half_bits  # in place: at 700 × 2300 the temporaries cost more than the product
    hamming += half_bits
    return torch.from_numpy(np.rint(hamming, out=hamming))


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


def pair_distances(query: np.ndarray, train: np.ndarray, iq: np.ndarray, it: np.ndarray) -> np.ndarray:
    """Distances of chosen pairs: L2 for unit float descriptors, Hamming (bits) for packed binary ones.

    Float rows are gathered in cache-sized blocks (5× faster than one gather at ~25k pairs of 256-d rows).
    """
    if query.dtype == np.uint8:
        if query.shape[1] % 8 == 0:  # 64-bit words: a quarter of the popcounts and sums of bytes
            query, train = np.ascontiguousarray(query).view(np.uint64), np.ascontiguousarray(train).view(np.uint64)
        return np.bitwise_count(query[iq] ^ train[it]).sum(axis=1).astype(np.float32)
    out = np.empty(len(iq), np.result_type(query.dtype, train.dtype))
    rows = max(1, _PAIR_BLOCK_BYTES // max(1, query.shape[1] * query.itemsize))
    for start in range(0, len(iq), rows):
        block = slice(start, start + rows)
        dots = np.einsum("ij,ij->i", query[iq[block]], train[it[block]])
        out[block] = np.sqrt(np.maximum(2.0 - 2.0 * dots, 0.0))
    return out


def distance_matrix(query: np.ndarray, train: np.ndarray) -> np.ndarray:
    """All query×train distances in the units of `pair_distances`, through one matrix product."""
    if query.dtype == np.uint8:
        return hamming_distances(query, train).numpy()
    return np.sqrt(np.maximum(2.0 - 2.0 * (query @ train.T), 0.0))


def radius_pairs(query_xy: np.ndarray, train_xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All (i_query, i_train) with ‖query_xy − train_xy‖ <= radius, through a grid of radius-sized cells.

    Query cells are keyed row-major, so the 3 cells of a row next to a train point are one sorted run: three
    searchsorted ranges per train point instead of nine (2× faster at ~700 keypoints × 1500 map points). When the
    cells hold more than a sixth of all query × train pairs (a wide radius on a small image), testing every pair is
    cheaper than gathering the candidates (3.7 against 8 ms at 600 × 1300, radius 40 px on 320×240). Pairs come
    train-major (sorted by i_train), which lets best_per_group skip its sort.
    """
    if len(query_xy) == 0 or len(train_xy) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cell = max(float(radius), 1.0)
    span = 1 << 20
    qc = np.floor(query_xy / cell).astype(np.int64)
    qkey = qc[:, 1] * span + qc[:, 0]
    order = np.argsort(qkey, kind="stable")
    sorted_keys = qkey[order]
    tc = np.floor(train_xy / cell).astype(np.int64)
    row_keys = ((tc[:, 1][:, None] + np.arange(-1, 2)) * span + tc[:, 0][:, None]).ravel()  # train × 3 rows
    lo = np.searchsorted(sorted_keys, row_keys - 1, "left")
    counts = np.searchsorted(sorted_keys, row_keys + 1, "right") - lo
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if total > DENSE_PAIR_SHARE * len(query_xy) * len(train_xy):
        d2 = (train_xy[:, None, 0] - query_xy[None, :, 0]) ** 2
        d2 += (train_xy[:, None, 1] - query_xy[None, :, 1]) ** 2
        it, iq = np.divmod(np.flatnonzero(d2 <= radius * radius), len(query_xy))
        return iq, it
    iq = order[np.arange(total) - np.repeat(np.cumsum(counts) - counts - lo, counts)]
    it = np.repeat(np.repeat(np.arange(len(train_xy)), 3), counts)
    d = query_xy[iq] - train_xy[it]
    near = np.einsum("ij,ij->i", d, d) <= radius * radius
    return iq[near], it[near]


def best_per_group(group: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For pairs tagged by `group`: index of each group's smallest distance, that distance, and the second smallest
    (inf where a group has one pair). Returned for the groups that have pairs, as arrays over those groups."""
    if len(group) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)
    if np.all(group[1:] >= group[:-1]):  # already grouped (radius_pairs' pairs): segment minima, no sort
        return _best_per_sorted_group(group, dist)
    # one stable argsort of group·span + distance orders by (group, distance) like a lexsort, 3× faster; span
    # exceeds every distance, so groups never interleave
    span = float(np.max(dist)) + 1.0
    order = np.argsort(group * span + dist.astype(np.float64), kind="stable")
    g, d = group[order], dist[order]
    first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    second = first + 1
    has_second = second < len(g)
    has_second[has_second] = g[second[has_second]] == g[first[has_second]]
    d2 = np.full(len(first), np.inf, np.float32)
    d2[has_second] = d[second[has_second]]
    return order[first], d[first], d2


def _best_per_sorted_group(group: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """best_per_group for a non-decreasing `group`, with the same ties (the first pair of a group's smallest
    distance) from two segment minima: 4× faster than the sort at ~100k pairs."""
    first = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    counts = np.diff(np.r_[first, len(group)])
    d1 = np.minimum.reduceat(dist, first)
    at_min = np.flatnonzero(dist == np.repeat(d1, counts))
    best = at_min[np.r_[True, group[at_min[1:]] != group[at_min[:-1]]]]  # first pair at each group's minimum
    rest = dist.astype(np.float32, copy=True)
    rest[best] = np.inf
    d2 = np.minimum.reduceat(rest, first)
    return best, d1, d2


@dataclass(frozen=True)
class NearestNeighbourMatcher:
    """The tracker's matcher (slam.matcher.Matcher): mutual nearest neighbours with Lowe's ratio test, radius-guided
    and candidate-restricted search. Pairs are M×2 int64 (i_query, i_train).

    Descriptors: N×D unit-norm float32 (L2) or N×32 uint8 packed bits (Hamming), told apart by dtype.
    max_distance: L2 for unit float descriptors (√2 for orthogonal ones); max_hamming: bits for binary ones.
    """

    ratio: float = 0.85
    max_distance: float = 1.0
    max_hamming: int = 64

    def _limit(self, descriptors: np.ndarray) -> float:
        return float(self.max_hamming) if descriptors.dtype == np.uint8 else self.max_distance

    def match(self, query: np.ndarray, train: np.ndarray) -> np.ndarray:
        if len(query) == 0 or len(train) == 0:
            return np.zeros((0, 2), np.int64)
        D = distance_matrix(query, train)
        best_t = np.argmin(D, axis=1)
        rows = np.arange(len(query))
        d1 = D[rows, best_t]
        mutual = np.argmin(D, axis=0)[best_t] == rows
        D[rows, best_t] = np.inf  # the runner-up is the row minimum without the best (5× faster than a partition)
        d2 = D.min(axis=1)
        ok = mutual & (d1 <= self._limit(query)) & (d1 < self.ratio * d2)
        return np.stack([rows[ok], best_t[ok]], axis=1).astype(np.int64)

    def match_guided(self, query: np.ndarray, query_xy: np.ndarray, train: np.ndarray, train_xy: np.ndarray,
                     radius: float) -> np.ndarray:
        """Each train descriptor (predicted at train_xy) to its best query keypoint within radius, one-to-one."""
        iq, it = radius_pairs(query_xy, train_xy, radius)
        return self.match_candidates(query, train, iq, it)

    def match_candidates(self, query: np.ndarray, train: np.ndarray, iq: np.ndarray, it: np.ndarray) -> np.ndarray:
        """Each train descriptor to its best query among the candidate pairs (iq[k], it[k]), one-to-one."""
        if len(iq) == 0:
            return np.zeros((0, 2), np.int64)
        dist = pair_distances(query, train, iq, it)
        pick, d1, d2 = best_per_group(it, dist)
        ok = (d1 <= self._limit(query)) & (d1 < self.ratio * d2)
        iq, it, d1 = iq[pick[ok]], it[pick[ok]], d1[ok]
        # one map point per keypoint: a keypoint claimed twice keeps the closer descriptor
        pick, _, _ = best_per_group(iq, d1)
        return np.stack([iq[pick], it[pick]], axis=1).astype(np.int64)
