"""What the tracker needs from a descriptor matcher, and a brute-force numpy implementation of it.

The tracker and mapper only call the three methods of `Matcher`, so any matcher plugs in through a thin adapter
(frontend.matching.FrontendMatcher has match and match_guided). Descriptors are N×D float32 with unit norm (L2
distance) or N×32 uint8 packed bits (Hamming distance).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Matcher(Protocol):
    def match(self, query: np.ndarray, train: np.ndarray) -> np.ndarray:
        """M×2 int index pairs (i_query, i_train): mutual nearest neighbours that pass the ratio test."""

    def match_guided(self, query: np.ndarray, query_xy: np.ndarray, train: np.ndarray, train_xy: np.ndarray,
                     radius: float) -> np.ndarray:
        """M×2 int pairs (i_query, i_train), one-to-one: each train descriptor (a map point predicted at train_xy)
        to its best query keypoint within `radius` pixels, if that one passes the threshold and ratio test."""

    def match_candidates(self, query: np.ndarray, train: np.ndarray, iq: np.ndarray, it: np.ndarray) -> np.ndarray:
        """M×2 int pairs (i_query, i_train), one-to-one, chosen among the candidate pairs (iq[k], it[k]) (e.g. those
        a geometric constraint allows): each train descriptor to its best candidate query by threshold and ratio."""


def as_signed_unit(descriptors: np.ndarray) -> np.ndarray:
    """Float descriptors as they are; packed bits as ±1/√bits vectors, for which ‖a−b‖² = 4·hamming/bits."""
    if descriptors.dtype != np.uint8:
        return np.asarray(descriptors, dtype=np.float32)
    bits = np.unpackbits(descriptors, axis=1).astype(np.float32)
    return (2 * bits - 1) / np.sqrt(bits.shape[1], dtype=np.float32)


def pair_distances(query: np.ndarray, train: np.ndarray, iq: np.ndarray, it: np.ndarray) -> np.ndarray:
    """Distances of chosen pairs: L2 for float descriptors, Hamming (bits) for packed binary ones."""
    if query.dtype == np.uint8:
        return np.bitwise_count(query[iq] ^ train[it]).sum(axis=1).astype(np.float32)
    dots = np.einsum("ij,ij->i", query[iq], train[it])
    return np.sqrt(np.maximum(2.0 - 2.0 * dots, 0.0))


def distance_matrix(query: np.ndarray, train: np.ndarray) -> np.ndarray:
    """All query×train distances in the units of `pair_distances`, through one matrix product."""
    if query.dtype == np.uint8:
        bits = query.shape[1] * 8
        dots = as_signed_unit(query) @ as_signed_unit(train).T
        return np.rint((1.0 - dots) * bits / 2).astype(np.float32)
    return np.sqrt(np.maximum(2.0 - 2.0 * (query @ train.T), 0.0))


def radius_pairs(query_xy: np.ndarray, train_xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All (i_query, i_train) with ‖query_xy − train_xy‖ <= radius, through a grid of radius-sized cells."""
    if len(query_xy) == 0 or len(train_xy) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cell = max(float(radius), 1.0)
    span = 1 << 20
    qc = np.floor(query_xy / cell).astype(np.int64)
    qkey = qc[:, 0] * span + qc[:, 1]
    order = np.argsort(qkey, kind="stable")
    sorted_keys = qkey[order]
    tc = np.floor(train_xy / cell).astype(np.int64)
    starts, counts, owners = [], [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            key = (tc[:, 0] + dx) * span + tc[:, 1] + dy
            lo = np.searchsorted(sorted_keys, key, "left")
            hi = np.searchsorted(sorted_keys, key, "right")
            starts.append(lo)
            counts.append(hi - lo)
            owners.append(np.arange(len(train_xy)))
    starts, counts, owners = np.concatenate(starts), np.concatenate(counts), np.concatenate(owners)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    offsets = np.repeat(np.cumsum(counts) - counts, counts)
    iq = order[np.repeat(starts, counts) + np.arange(total) - offsets]
    it = np.repeat(owners, counts)
    near = np.sum((query_xy[iq] - train_xy[it]) ** 2, axis=1) <= radius * radius
    return iq[near], it[near]


def best_per_group(group: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For pairs tagged by `group`: index of each group's smallest distance, that distance, and the second smallest
    (inf where a group has one pair). Returned for the groups that have pairs, as arrays over those groups."""
    if len(group) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)
    order = np.lexsort((dist, group))
    g, d = group[order], dist[order]
    first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    second = first + 1
    has_second = second < len(g)
    has_second[has_second] = g[second[has_second]] == g[first[has_second]]
    d2 = np.full(len(first), np.inf, np.float32)
    d2[has_second] = d[second[has_second]]
    return order[first], d[first], d2


@dataclass(frozen=True)
class NearestNeighbourMatcher:
    """Brute-force matcher: mutual nearest neighbours with Lowe's ratio test, and radius-guided search.

    max_distance: L2 for unit float descriptors (√2 for orthogonal ones), in bits for binary ones.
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
        if D.shape[1] > 1:
            d2 = np.partition(D, 1, axis=1)[:, 1]
        else:
            d2 = np.full(len(query), np.inf, np.float32)
        mutual = np.argmin(D, axis=0)[best_t] == rows
        ok = mutual & (d1 <= self._limit(query)) & (d1 < self.ratio * d2)
        return np.stack([rows[ok], best_t[ok]], axis=1).astype(np.int64)

    def match_guided(self, query: np.ndarray, query_xy: np.ndarray, train: np.ndarray, train_xy: np.ndarray,
                     radius: float) -> np.ndarray:
        iq, it = radius_pairs(query_xy, train_xy, radius)
        return self.match_candidates(query, train, iq, it)

    def match_candidates(self, query: np.ndarray, train: np.ndarray, iq: np.ndarray, it: np.ndarray) -> np.ndarray:
        if len(iq) == 0:
            return np.zeros((0, 2), np.int64)
        dist = pair_distances(query, train, iq, it)
        pick, d1, d2 = best_per_group(it, dist)
        ok = (d1 <= self._limit(query)) & (d1 < self.ratio * d2)
        iq, it, d1 = iq[pick[ok]], it[pick[ok]], d1[ok]
        # one map point per keypoint: a keypoint claimed twice keeps the closer descriptor
        pick, _, _ = best_per_group(iq, d1)
        return np.stack([iq[pick], it[pick]], axis=1).astype(np.int64)
