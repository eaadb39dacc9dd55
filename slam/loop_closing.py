"""Loop closure: place recognition, temporal consistency, geometric verification and robust pose-graph correction.

Follows ORB-SLAM's LoopClosing (Mur-Artal et al. 2015, Sec. VII): candidates score at least as well as the query's
own covisible keyframes, must be confirmed by consecutive keyframes, then survive geometric verification: PnP RANSAC
of the query's keypoints against the candidate's points, a projection search of the candidate's neighbourhood and
motion-only BA, plus (monocular) the scale between the two sides from depth ratios, which makes it a Sim(3); RGB-D
loops are SE(3). Reprojection-based, because 3-D point clouds of a monocular map are too noisy in depth for an
accurate 3-D-3-D fit. The relative transform becomes a loop edge; GNC over the keyframe pose graph keeps it or
rejects it, and refused loops that agree pairwise with each other (PCM) are accepted together; an accepted loop moves
keyframes and points (each point with its reference keyframe) and fuses the duplicated points across the loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slam.config import SlamConfig
from slam.geometry import invert, similarity, split_similarity, transform
from slam.local_mapping import fuse_points_into, visible_mask
from slam.loop_consistency import ConsistencyOptions, LoopMeasurement, consistency_graph, maximum_clique
from slam.map import Keyframe, Map
from slam.matcher import DescriptorFrameMatcher, FrameMatcher, Matcher
from slam.place_recognition import KeyframeDatabase
from slam.pose_refinement import pnp_ransac, refine_pose
from slam.pose_graph import PoseGraphEdge, PoseGraphOptions, optimise_pose_graph, relative
from slam.results import LoopClosure


LOOP_COOLDOWN_KEYFRAMES = 10  # no new detection this soon after a closed loop (ORB-SLAM's rule)
MAX_WAITING_LOOPS = 50  # refused loops kept for the pairwise-consistency test, newest first


@dataclass
class LoopHypothesis:
    """A verified loop: S_match_query (4×4 [s·R t]) and the query keypoints matched to the match side's points."""

    S_match_query: np.ndarray
    query_kp: np.ndarray
    match_points: np.ndarray


class LoopCloser:
    def __init__(self, map_: Map, K: np.ndarray, config: SlamConfig, matcher: Matcher, database: KeyframeDatabase,
                 similarity_mode: bool, frame_matcher: FrameMatcher | None = None):
        """`frame_matcher` matches the query keyframe to a candidate (default: `matcher` on descriptors)."""
        self.map, self.K, self.config, self.matcher, self.database = map_, K, config, matcher, database
        self.frame_matcher = frame_matcher or DescriptorFrameMatcher(matcher)
        self.similarity_mode = similarity_mode
        self.loops: list[LoopClosure] = []
        self._groups: list[tuple[set[int], int]] = []
        self._last_loop_kf = -(10**9)
        self._waiting: list[LoopClosure] = []  # verified loops GNC refused, for the pairwise-consistency test
        # translation sigmas as a share of the median keyframe spacing: the same in metres and monocular units
        self.pose_graph_options = PoseGraphOptions(translation_sigma=0.1)
        self.consistency_options = ConsistencyOptions()

    # ---- detection -------------------------------------------------------------------------------------------
    def detect(self, kf: Keyframe) -> list[int]:
        """Candidate keyframes for a loop with kf that consecutive keyframes have agreed on."""
        c = self.config
        if kf.id < c.loop_min_keyframe_gap or kf.id - self._last_loop_kf < LOOP_COOLDOWN_KEYFRAMES:
            self._groups = []
            return []
        bow = self.database.vector(kf.id)
        neighbours, _ = self.map.covisible(kf)
        min_score = 0.0
        if len(neighbours):
            min_score = float(KeyframeDatabase.score(bow, np.stack([self.database.vector(n) for n in neighbours[:10]]))
                              .min())
        exclude = np.concatenate([neighbours, np.arange(kf.id - c.loop_min_keyframe_gap + 1, kf.id + 1)])
        candidates, scores = self.database.query(bow, exclude=exclude, min_score=min_score, top=5)
        if len(scores):
            candidates = candidates[scores >= 0.75 * scores[0]]
        groups, confirmed = [], []
        for cand in candidates:
            group = {int(cand)} | {int(x) for x in self.map.covisible(self.map.keyframes[cand])[0][:10]}
            count = 1 + max((n for g, n in self._groups if g & group), default=0)
            groups.append((group, count))
            if count >= c.loop_consistency:
                confirmed.append(int(cand))
        self._groups = groups
        return confirmed

    # ---- verification ----------------------------------------------------------------------------------------
    def verify(self, kf: Keyframe, cand: Keyframe) -> LoopHypothesis | None:
        """The query keyframe's pose in the candidate's map, from PnP RANSAC on descriptor matches to the
        candidate's points and a projection search of the candidate's neighbourhood, refined by motion-only BA;
        in monocular mode the scale between the two sides from the depth ratios of points both sides have.
        Pairs that kept their pixel are left out: what the projector paints (dots, a denoiser's residue of them)
        matches across any two keyframes at the same pixel and would place the query at the candidate's pose (on
        CLEAR-IR SQ1 ELL, RGB-D, 26 of 28 verified loops); a revisit of the very same pose is missed for it."""
        c, P = self.config, self.map.points
        kp_b = np.flatnonzero(cand.point_ids >= 0)
        pairs = self.frame_matcher.match_frames(kf.features, cand.features.subset(kp_b))
        uv = kf.features.keypoints.astype(np.float64)
        still = np.linalg.norm(uv[pairs[:, 0]] - cand.features.keypoints[kp_b[pairs[:, 1]]], axis=1)
        pairs = pairs[still >= c.fixed_pattern_px]  # the projector's pattern: it says "the candidate's pose"
        if len(pairs) < c.loop_min_matches:
            return None
        X = P.position[cand.point_ids[kp_b[pairs[:, 1]]]]
        T_w_a, inl = pnp_ransac(self.K, X, uv[pairs[:, 0]], c.pnp_reprojection_px, c.loop_ransac_iterations)
        if T_w_a is None or inl.sum() < c.loop_min_inliers // 2:
            return None
        T_w_a, inl = refine_pose(self.K, T_w_a, X, uv[pairs[:, 0]], c.pixel_sigma)
        if inl.sum() < c.loop_min_inliers // 2:
            return None
        # search the candidate's neighbourhood from the query pose implied by the loop
        local = self.map.local_points(np.concatenate([[cand.id], self.map.covisible(cand)[0][:10]]))
        ok, proj = visible_mask(self.K, kf.features.image_size, T_w_a, P.position[local], P.normal[local],
                                c.max_view_angle_deg)
        found = self.matcher.match_guided(kf.features.descriptors, kf.features.keypoints, P.descriptor[local[ok]],
                                          proj[ok], 2 * c.refine_radius)
        if len(found) < c.loop_min_inliers:
            return None
        kp, pid = found[:, 0], local[ok][found[:, 1]]
        T_w_a, inl = refine_pose(self.K, T_w_a, P.position[pid], uv[kp], c.pixel_sigma)
        kp, pid = kp[inl], pid[inl]
        if len(kp) < c.loop_min_inliers:
            return None
        scale = 1.0
        if self.similarity_mode:
            own = kf.point_ids[kp] >= 0
            if own.sum() < 10:
                return None
            z_query = transform(invert(kf.T_world_cam), P.position[kf.point_ids[kp[own]]])[:, 2]
            z_match = transform(invert(T_w_a), P.position[pid[own]])[:, 2]
            good = (z_query > 0) & (z_match > 0)
            if good.sum() < 10:
                return None
            scale = float(np.median(z_match[good] / z_query[good]))
        S_b_a = invert(cand.T_world_cam) @ T_w_a @ np.diag([scale, scale, scale, 1.0])
        return LoopHypothesis(S_b_a, kp, pid)

    # ---- correction ------------------------------------------------------------------------------------------
    def process(self, kf: Keyframe) -> LoopClosure | None:
        """Detect, verify and close a loop at a new keyframe; returns the record of a verified loop, if any."""
        for cand in self.detect(kf):
            hyp = self.verify(kf, self.map.keyframes[cand])
            if hyp is None:
                continue
            loop = self.add_loop(cand, kf.id, hyp.S_match_query, len(hyp.match_points), external=False)
            if loop.accepted:
                self._fuse_loop(kf, self.map.keyframes[cand], hyp)
                self._last_loop_kf = kf.id
                self._groups = []
            return loop
        return None

    def add_loop(self, match_kf: int, query_kf: int, S_match_query: np.ndarray, n_inliers: int,
                 external: bool) -> LoopClosure:
        """Add a loop edge, optimise the pose graph robustly and, if GNC keeps the edge, correct the map.

        A loop GNC refuses waits: once enough waiting loops agree pairwise (PCM), the largest such set goes in as
        trusted loops, since it is then the drifted odometry between the two places that is wrong, not the loops.
        Accepted loops stay in later optimisations, re-expressed in the corrected map; waiting loops are dropped
        when the map is corrected (their scale and offset refer to the map before).
        """
        loop = LoopClosure(query_kf, match_kf, S_match_query.copy(), n_inliers, False, external)
        self.loops.append(loop)
        poses = np.stack([k.T_world_cam for k in self.map.keyframes])
        step = np.linalg.norm(np.diff(poses[self.map.kf_alive, :3, 3], axis=0), axis=1)
        unit = float(np.median(step)) if len(step) and np.median(step) > 0 else 1.0
        if self._correct(poses, unit, [loop], trusted=False):
            return loop
        group = self._consistent_group(loop, poses, unit)
        if len(group) >= self.config.loop_group_size and self._correct(poses, unit, group, trusted=True):
            return loop
        self._waiting = (self._waiting + [loop])[-MAX_WAITING_LOOPS:]
        return loop

    def _correct(self, poses: np.ndarray, unit: float, new: list[LoopClosure], trusted: bool) -> bool:
        """Optimise the pose graph with the accepted loops and `new` ones; if the new ones are kept, apply it."""
        # the graph's nodes are the keyframes not culled, in order; loops' keyframes are never culled
        alive = np.flatnonzero(self.map.kf_alive)
        node = np.full(len(poses), -1)
        node[alive] = np.arange(len(alive))
        poses = poses[alive]
        odometry = [PoseGraphEdge(n - 1, n, relative(poses[n - 1], poses[n])) for n in range(1, len(alive))]
        kept = [lc for lc in self.loops if lc.accepted]
        edges = [PoseGraphEdge(node[lc.match_kf], node[lc.query_kf],
                               relative(poses[node[lc.match_kf]], poses[node[lc.query_kf]])) for lc in kept]
        edges += [PoseGraphEdge(node[lc.match_kf], node[lc.query_kf], lc.T_match_query) for lc in new]
        result = optimise_pose_graph(poses, odometry, edges, self.similarity_mode, self.pose_graph_options,
                                     length_unit=unit,
                                     trusted_loops=tuple(range(len(kept), len(edges))) if trusted else ())
        if not result.loop_inliers[len(kept):].all():
            return False
        for lc, ok in zip(kept, result.loop_inliers[:len(kept)]):
            lc.accepted = bool(ok)
        for lc in new:
            lc.accepted = True
        self._waiting = []
        self._apply(alive, node, result.S_world_node)
        return True

    def _consistent_group(self, loop: LoopClosure, poses: np.ndarray, unit: float) -> list[LoopClosure]:
        """The largest set of waiting loops that agree pairwise with each other and with `loop`, `loop` included."""
        candidates = self._waiting + [loop]
        measured = [LoopMeasurement(lc.match_kf, lc.query_kf, lc.T_match_query) for lc in candidates]
        adjacency = consistency_graph(measured, poses, self.similarity_mode, unit, self.consistency_options)
        return [candidates[i] for i in maximum_clique(adjacency, containing=len(candidates) - 1)]

    def _apply(self, kf_ids: np.ndarray, node: np.ndarray, S_world_kf: np.ndarray) -> None:
        """Move keyframes `kf_ids` (pose-graph nodes `node[kf_id]`) to their optimised poses; points ride along with
        their reference keyframes."""
        kfs = [self.map.keyframes[k] for k in kf_ids]
        T_old_inv = invert(np.stack([k.T_world_cam for k in kfs]))
        P = self.map.points
        alive = np.flatnonzero(P.alive)
        ref = node[P.ref_kf[alive]]
        X_ref = np.einsum("nij,nj->ni", T_old_inv[ref, :3, :3], P.position[alive]) + T_old_inv[ref, :3, 3]
        P.position[alive] = np.einsum("nij,nj->ni", S_world_kf[ref, :3, :3], X_ref) + S_world_kf[ref, :3, 3]
        normal = np.einsum("nij,nj->ni", S_world_kf[ref, :3, :3] @ T_old_inv[ref, :3, :3], P.normal[alive])
        P.normal[alive] = normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        for k, S in zip(kfs, S_world_kf):
            R, t, s = split_similarity(S)
            k.T_world_cam = similarity(R, t, 1.0)
            k.local_scale *= s
        self.map.version += 1

    def _fuse_loop(self, kf: Keyframe, match_kf: Keyframe, hyp: LoopHypothesis) -> None:
        """Merge the query side's duplicates into the older points across the loop and link the two places."""
        existing = kf.point_ids[hyp.query_kp]
        new_obs = (existing < 0) & ~np.isin(hyp.match_points, kf.point_ids)
        self.map.add_observations(kf, hyp.query_kp[new_obs], hyp.match_points[new_obs])
        has = existing >= 0
        self.map.fuse_points(existing[has], hyp.match_points[has])
        old_side = self.map.local_points(np.concatenate([[match_kf.id], self.map.covisible(match_kf)[0][:10]]))
        for k in np.concatenate([[kf.id], self.map.covisible(kf)[0][:5]]):
            fuse_points_into(self.map, self.map.keyframes[k], old_side, self.K, self.matcher,
                             self.config.fuse_radius, self.config.max_view_angle_deg)

