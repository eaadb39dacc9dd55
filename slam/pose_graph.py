"""Robust pose-graph optimisation of keyframes in GTSAM: SE(3) for RGB-D, Sim(3) for monocular maps.

Odometry edges between consecutive keyframes are trusted (GNC known inliers), as are loops the caller vouches for;
other loop edges go through graduated non-convexity with a truncated-least-squares loss (Yang et al. 2020,
"Graduated Non-Convexity for Robust Spatial Perception"), which drives the weight of a loop that contradicts the rest
of the graph to zero. Those are reported as rejected. (GNC replaces any robust kernel with its own weights, so every
edge here carries a plain Gaussian noise model.)
"""
from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from slam.geometry import invert_similarity, similarity, split_similarity


@dataclass
class PoseGraphEdge:
    """Relative transform `S_i_j` (4×4 rigid or similarity) mapping node-j coordinates into node i's."""

    i: int
    j: int
    S_i_j: np.ndarray


@dataclass(frozen=True)
class PoseGraphOptions:
    rotation_sigma: float = 0.01  # rad, odometry edges
    translation_sigma: float = 0.02  # length units (metres in RGB-D), odometry edges
    scale_sigma: float = 0.03  # log-scale, odometry edges (Sim(3) only): monocular scale drifts fast
    loop_sigma_factor: float = 3.0  # loop edges are this much looser than odometry
    inlier_probability: float = 0.99  # GNC inlier threshold as a χ² quantile of each factor's dimension
    max_iterations: int = 100


@dataclass
class PoseGraphResult:
    S_world_node: np.ndarray  # N×4×4 similarities (scale 1 in SE(3) mode)
    loop_weights: np.ndarray  # GNC weight per loop edge, 0 = rejected … 1 = inlier
    loop_inliers: np.ndarray


def _to_gtsam(S: np.ndarray, similarity_mode: bool):
    if not similarity_mode:
        return gtsam.Pose3(S)
    R, t, s = split_similarity(S)
    return gtsam.Similarity3(gtsam.Rot3(R), t / s, s)  # gtsam's Sim(3) acts as s·(R·x + t)


def _from_gtsam(value, similarity_mode: bool) -> np.ndarray:
    if not similarity_mode:
        return value.matrix()
    s = value.scale()
    return similarity(value.rotation().matrix(), s * value.translation(), s)


def optimise_pose_graph(S_world_node: np.ndarray, odometry: list[PoseGraphEdge], loops: list[PoseGraphEdge],
                        similarity_mode: bool, options: PoseGraphOptions = PoseGraphOptions(),
                        length_unit: float = 1.0, trusted_loops: tuple[int, ...] = ()) -> PoseGraphResult:
    """Optimise node poses given trusted odometry and candidate loops; node 0 is held fixed.

    length_unit scales the translation sigmas (monocular maps have an arbitrary unit of length); trusted_loops
    index loops that GNC must keep (a set already shown consistent by other means).
    """
    o = options
    sig = [o.rotation_sigma] * 3 + [o.translation_sigma * length_unit] * 3 + ([o.scale_sigma] if similarity_mode else [])
    odo_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(sig))
    loop_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(sig) * o.loop_sigma_factor)
    Between = gtsam.BetweenFactorSimilarity3 if similarity_mode else gtsam.BetweenFactorPose3
    Prior = gtsam.PriorFactorSimilarity3 if similarity_mode else gtsam.PriorFactorPose3
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for n, S in enumerate(S_world_node):
        values.insert(n, _to_gtsam(S, similarity_mode))
    graph.add(Prior(0, _to_gtsam(S_world_node[0], similarity_mode),
                    gtsam.noiseModel.Isotropic.Sigma(len(sig), 1e-6)))
    for e in odometry:
        graph.add(Between(e.i, e.j, _to_gtsam(e.S_i_j, similarity_mode), odo_noise))
    n_trusted = graph.size()
    for e in loops:
        graph.add(Between(e.i, e.j, _to_gtsam(e.S_i_j, similarity_mode), loop_noise))
    if not loops:
        return PoseGraphResult(S_world_node.copy(), np.zeros(0), np.zeros(0, bool))
    lm = gtsam.LevenbergMarquardtParams()
    lm.setMaxIterations(o.max_iterations)
    params = gtsam.GncLMParams(lm)
    params.setLossType(gtsam.GncLossType.TLS)
    params.setKnownInliers(list(range(n_trusted)) + [n_trusted + i for i in trusted_loops])
    optimizer = gtsam.GncLMOptimizer(graph, values, params)
    optimizer.setInlierCostThresholdsAtProbability(o.inlier_probability)
    result = optimizer.optimize()
    weights = np.asarray(optimizer.getWeights())[n_trusted:]
    S_out = np.stack([_from_gtsam(_at(result, n, similarity_mode), similarity_mode) for n in range(len(S_world_node))])
    return PoseGraphResult(S_out, weights, weights > 0.5)


def _at(values: gtsam.Values, key: int, similarity_mode: bool):
    return values.atSimilarity3(key) if similarity_mode else values.atPose3(key)


def relative(S_world_a: np.ndarray, S_world_b: np.ndarray) -> np.ndarray:
    """S_a_b from two world-frame similarities (or rigid transforms)."""
    return invert_similarity(S_world_a) @ S_world_b
