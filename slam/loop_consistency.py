"""Pairwise consistency of loop closures (Mangelson et al. 2018, "Pairwise Consistent Measurement Set Maximization
for Robust Multi-robot Map Merging").

Two loops i (query q_i seen from match m_i) and j agree when the cycle q_i → q_j (odometry), q_j → m_j (loop j),
m_j → m_i (odometry), m_i → q_i (loop i) closes, within what the two odometry chains and the two loop measurements
allow. The cycle uses odometry only between keyframes close in time on each side, so the test still holds when the
odometry between the two places, a lap apart, has drifted by tens of degrees: the case in which a global test (GNC
over the whole graph) refuses true loops. The largest set of loops that all agree is a maximum clique of the
consistency graph.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slam.geometry import invert_similarity, rotation_angle, split_similarity

# χ² 0.99 quantiles for the cycle error's dimension: SE(3) 6, Sim(3) 7
CHI2_99 = {6: 16.812, 7: 18.475}


@dataclass(frozen=True)
class ConsistencyOptions:
    """Sigmas of the cycle test; translations in keyframe spacings (the same in metres and monocular units)."""

    odometry_rotation_sigma: float = 0.02  # rad, per keyframe of odometry chain
    odometry_translation_sigma: float = 0.1  # spacings, per keyframe of chain
    odometry_scale_sigma: float = 0.02  # log-scale, per keyframe of chain
    loop_rotation_sigma: float = 0.03  # rad, per loop measurement
    loop_translation_sigma: float = 0.3  # spacings, per loop measurement
    loop_scale_sigma: float = 0.05  # log-scale, per loop measurement


@dataclass(frozen=True)
class LoopMeasurement:
    """A loop's keyframes and its measured S_match_query (4×4 [s·R t])."""

    match_kf: int
    query_kf: int
    S_match_query: np.ndarray


def cycle_distance(a: LoopMeasurement, b: LoopMeasurement, S_world_kf: np.ndarray, similarity_mode: bool,
                   length_unit: float, options: ConsistencyOptions = ConsistencyOptions()) -> float:
    """Squared Mahalanobis size of the cycle a → b round the two places (χ² with 6 or 7 degrees of freedom)."""
    o = options
    odo_query = invert_similarity(S_world_kf[a.query_kf]) @ S_world_kf[b.query_kf]
    odo_match = invert_similarity(S_world_kf[b.match_kf]) @ S_world_kf[a.match_kf]
    cycle = a.S_match_query @ odo_query @ invert_similarity(b.S_match_query) @ odo_match
    R, t, s = split_similarity(cycle)
    chain = abs(a.query_kf - b.query_kf) + abs(a.match_kf - b.match_kf)
    var_r = chain * o.odometry_rotation_sigma**2 + 2 * o.loop_rotation_sigma**2
    var_t = chain * o.odometry_translation_sigma**2 + 2 * o.loop_translation_sigma**2
    d2 = float(rotation_angle(R)) ** 2 / var_r + float(t @ t) / length_unit**2 / var_t
    if similarity_mode:
        d2 += np.log(s) ** 2 / (chain * o.odometry_scale_sigma**2 + 2 * o.loop_scale_sigma**2)
    return float(d2)


def consistency_graph(loops: list[LoopMeasurement], S_world_kf: np.ndarray, similarity_mode: bool,
                      length_unit: float, options: ConsistencyOptions = ConsistencyOptions()) -> np.ndarray:
    """N×N boolean adjacency: which pairs of loops agree (the diagonal is False)."""
    gate = CHI2_99[7 if similarity_mode else 6]
    n = len(loops)
    adjacency = np.zeros((n, n), bool)
    for i in range(n):
        for j in range(i + 1, n):
            d2 = cycle_distance(loops[i], loops[j], S_world_kf, similarity_mode, length_unit, options)
            adjacency[i, j] = adjacency[j, i] = d2 < gate
    return adjacency


def maximum_clique(adjacency: np.ndarray, containing: int) -> list[int]:
    """The largest set of mutually adjacent nodes that contains `containing` (Bron–Kerbosch with pivoting over its
    neighbours; the graphs here have tens of nodes)."""
    best: list[int] = []

    def expand(clique: list[int], candidates: set[int], excluded: set[int]) -> None:
        nonlocal best
        if not candidates:  # maximal only if nothing excluded could still join
            if not excluded and len(clique) > len(best):
                best = clique
            return
        if len(clique) + len(candidates) <= len(best):
            return
        pivot = max(candidates | excluded, key=lambda u: int(adjacency[u, list(candidates)].sum()))
        for v in list(candidates - set(np.flatnonzero(adjacency[pivot]).tolist())):
            neighbours = set(np.flatnonzero(adjacency[v]).tolist())
            expand(clique + [v], candidates & neighbours, excluded & neighbours)
            candidates.remove(v)
            excluded.add(v)

    expand([containing], set(np.flatnonzero(adjacency[containing]).tolist()), set())
    return sorted(best)
