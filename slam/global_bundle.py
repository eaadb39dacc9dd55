"""The end-of-run global bundle adjustment in independent pieces, so its memory follows the pieces, not the map.

With held poses (RGB-D: depth-posed keyframes, and the first keyframe) the global problem separates exactly: a point
seen by no free keyframe depends on nothing but itself, and free keyframes that share no point are independent. So:
the free keyframes are grouped into connected components (linked by the points they share), each component solved in
GTSAM with its points and every held keyframe that sees them as a prior, and the points no free keyframe sees refined
by the structure-only solver; both in chunks of about `chunk_points` points. One GTSAM graph over the whole map (3036
keyframes, 242k points) took 1.5 GiB at the end of a 10-minute looped RGB-D run (issue 26: memory flat in sequence
length). A monocular map has no held pose but the first, so it stays one component, as large as before.
"""
from __future__ import annotations

import numpy as np

from slam.bundle_adjustment import (BundleOptions, BundleProblem, BundleResult, prepare, solve_jointly,
                                    solve_structure)
from slam.map import Map


def free_components(problem: BundleProblem) -> tuple[np.ndarray, np.ndarray]:
    """Per free keyframe of `problem.window`, the label of its component (keyframes linked through shared points),
    and per row the label of its point's component (-1: a point no free keyframe sees)."""
    free = np.isin(problem.kfs, problem.window)
    kf_index = np.searchsorted(problem.window, problem.kfs[free])
    point_ids, point_index = np.unique(problem.pts[free], return_inverse=True)
    label = np.arange(len(problem.window))
    while True:  # min-label propagation, keyframe -> point -> keyframe, until nothing changes
        point_label = np.full(len(point_ids), len(label))
        np.minimum.at(point_label, point_index, label[kf_index])
        new = label.copy()
        np.minimum.at(new, kf_index, point_label[point_index])
        if np.array_equal(new, label):
            break
        label = new
    row_label = np.full(len(problem.rows), -1)
    seen = np.isin(problem.pts, point_ids)
    row_label[seen] = point_label[np.searchsorted(point_ids, problem.pts[seen])]
    return label, row_label


def _chunks(sizes: np.ndarray, limit: int) -> list[np.ndarray]:
    """Consecutive groups of components whose point counts add up to about `limit` (a larger one stays whole)."""
    groups, start, total = [], 0, 0
    for i, s in enumerate(sizes):
        if total and total + s > limit:
            groups.append(np.arange(start, i))
            start, total = i, 0
        total += s
    if len(sizes):
        groups.append(np.arange(start, len(sizes)))
    return groups


def _merge(results: list[BundleResult], n_keyframes: int) -> BundleResult:
    return BundleResult(n_keyframes, sum(r.n_points for r in results), sum(r.n_observations for r in results),
                        sum(r.error_before for r in results), sum(r.error_after for r in results),
                        np.concatenate([np.zeros(0, np.int64)] + [r.outlier_rows for r in results]))


def global_bundle_adjust(map_: Map, K: np.ndarray, window: np.ndarray, fixed: np.ndarray, rows: np.ndarray,
                         options: BundleOptions, chunk_points: int = 2000) -> BundleResult:
    """bundle_adjust's problem, solved as its independent pieces in chunks of about `chunk_points` points."""
    problem = prepare(map_, window, fixed, rows, options)
    label, row_label = free_components(problem)
    results = []
    components = np.unique(label)
    comp_of_row = np.searchsorted(components, row_label)  # meaningful where row_label >= 0
    joint = row_label >= 0
    pairs = np.unique(np.column_stack([comp_of_row[joint], problem.pts[joint]]), axis=0)
    n_points = np.bincount(pairs[:, 0], minlength=len(components))
    for group in _chunks(n_points, chunk_points):
        keep = joint & np.isin(comp_of_row, group)
        results.append(solve_jointly(map_, K, problem.subset(keep, problem.window[np.isin(label, components[group])]),
                                     options))
    held_only = np.flatnonzero(row_label < 0)
    held_only = held_only[np.argsort(problem.pts[held_only], kind="stable")]  # a point's rows stay in one chunk
    _, starts = np.unique(problem.pts[held_only], return_index=True)
    bounds = np.append(starts[::chunk_points], len(held_only))
    for a, b in zip(bounds[:-1], bounds[1:]):
        results.append(solve_structure(map_, K, problem.subset(held_only[a:b], np.zeros(0, np.int64)), options))
    return _merge(results, len(problem.window))
