"""Keyframes: when a tracked frame becomes one, what it adds to the map (its depth, the points optical flow
followed into it, candidates triangulated under enough parallax), and the candidates it leaves to follow.

A mixin of slam.system.Slam: it works on the Slam's map, mapper, loop closer and tracking state.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from frontend.features import Features
from slam.config import SlamConfig
from slam.frame_timing import reached
from slam.geometry import backproject, invert, project, transform
from slam.heap import release_free_heap
from slam.keyframe_culling import cull_keyframes
from slam.local_mapping import triangulate_checked
from slam.map import Keyframe
from slam.optical_flow import Candidates, PointTracks
from slam.tracking import FrameEstimate


@dataclass
class FrameRecord:
    """A tracked frame's pose relative to its reference keyframe (translation in that keyframe's scale then)."""

    t: float
    ref_kf: int
    T_ref_cam: np.ndarray
    ref_scale: float



def keyframe_due(since_s: float, n_inliers: int, ref_tracked: int, config: SlamConfig, ref_best: int = 0,
                 posed_by_depth: bool = False, view_overlap: float | None = None) -> bool:
    """Whether a tracked frame `since_s` seconds after the last keyframe becomes one: its tracked points dropped below
    a share of the reference keyframe's determined points (RGB-D, `view_overlap` given: the share of its depth
    keypoints in the reference's view dropped under `keyframe_view_overlap` instead), or the longest interval
    passed; never sooner than the
    shortest interval, unless the tracking weakened: under `keyframe_weak_ratio` of `ref_best`, the most inliers a
    frame has had against this reference (RGB-D, ORB-SLAM2's; 0: never), which a depth-posed frame may be with fewer
    than `keyframe_min_tracked`. In seconds, so that one configuration serves every frame rate: at 30 Hz a dark frame
    tracks under the ratio one frame after a keyframe (few matches, not an old reference), and a one-frame minimum
    made nearly every frame a keyframe (docs/robustness.md "Keyframes at 30 Hz", docs/tracker-speed.md "Fewer RGB-D
    keyframes")."""
    c = config
    if n_inliers < c.keyframe_min_tracked and not posed_by_depth:
        return False
    if n_inliers < c.keyframe_weak_ratio * ref_best:
        return True
    if not reached(since_s, c.keyframe_min_interval_s):
        return False
    if view_overlap is not None:
        return view_overlap < c.keyframe_view_overlap or reached(since_s, c.keyframe_max_interval_s)
    return n_inliers < c.keyframe_tracked_ratio * ref_tracked or reached(since_s, c.keyframe_max_interval_s)


def view_overlap(K: np.ndarray, size: tuple[int, int], T_world_cam: np.ndarray, T_world_ref: np.ndarray,
                 keypoints: np.ndarray, kp_depth: np.ndarray) -> float:
    """Share of a frame's keypoints with depth (> 0) whose 3-D point lies in the reference camera's view: in front
    of it and inside its image (1.0 without any depth: nothing says the view moved)."""
    has = kp_depth > 0
    if not has.any():
        return 1.0
    X = transform(T_world_cam, backproject(K, keypoints[has].astype(np.float64), kp_depth[has]))
    uv, z = project(K, invert(T_world_ref), X)
    w, h = size
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    return float(inside.mean())


class Keyframing:
    """Slam's keyframe decision and insertion, and the optical-flow candidates of its keyframes."""

    def _keyframe_tracks(self, kf: Keyframe) -> PointTracks:
        """Every map point a keyframe observes (the ones it made and those optical flow followed into it)."""
        seen = np.flatnonzero(kf.point_ids >= 0)
        return PointTracks(kf.features.keypoints[seen].astype(np.float64), kf.point_ids[seen])

    def _new_candidates(self, kf: Keyframe, kept: Candidates | None,
                        image_fixed: np.ndarray | None = None) -> Candidates:
        """The candidates still followed, and the keyframe's strongest keypoints with no map point that are not
        image-fixed and not already followed (within the fixed-pattern radius of one)."""
        c = self.config
        free = kf.point_ids < 0
        if image_fixed is not None:
            free[: len(image_fixed)] &= ~image_fixed
        start = np.flatnonzero(free)
        uv = kf.features.keypoints[start].astype(np.float64)
        if kept is not None and len(kept) and len(start):
            d2 = np.min(np.sum((uv[:, None, :] - kept.uv[None, :, :]) ** 2, axis=2), axis=1)
            start, uv = start[d2 > c.fixed_pattern_px**2], uv[d2 > c.fixed_pattern_px**2]
        room = max(c.flow_candidates - (len(kept) if kept is not None else 0), 0)
        start, uv = start[:room], uv[:room]
        fresh = Candidates(uv, np.full(len(start), kf.id, np.int64), start)
        if kept is None:
            return fresh
        return Candidates(np.concatenate([kept.uv, fresh.uv]), np.concatenate([kept.kf_id, fresh.kf_id]),
                          np.concatenate([kept.keypoint, fresh.keypoint]))

    def _triangulate_candidates(self, T_world_cam: np.ndarray, triangulate: bool,
                                ) -> tuple[Candidates, np.ndarray, Candidates]:
        """Candidates this pose sees under enough parallax from their keyframe (with their world points; none unless
        `triangulate`), and the rest still young enough to follow. A candidate whose keypoint got a map point
        meanwhile is dropped."""
        c, cand = self.config, self._candidates
        if cand is None or not len(cand):
            return Candidates.empty(), np.zeros((0, 3)), Candidates.empty()
        X, good = np.zeros((len(cand), 3)), np.zeros(len(cand), bool)
        free = np.zeros(len(cand), bool)
        for kf_id in np.unique(cand.kf_id):
            rows = np.flatnonzero(cand.kf_id == kf_id)
            kf = self.map.keyframes[kf_id]
            free[rows] = kf.point_ids[cand.keypoint[rows]] < 0
            X[rows], good[rows] = triangulate_checked(
                self.K, kf.T_world_cam, T_world_cam, kf.features.keypoints[cand.keypoint[rows]].astype(np.float64),
                cand.uv[rows], c.pixel_sigma, c.flow_min_parallax_deg)
        made = good & free & triangulate
        young = free & ~made & (cand.kf_id > len(self.map.keyframes) - c.flow_candidate_keyframes)
        return cand.subset(np.flatnonzero(made)), X[made], cand.subset(np.flatnonzero(young))

    def _need_keyframe(self, t: float, est: FrameEstimate, features: Features, kp_depth: np.ndarray | None) -> bool:
        """ORB-SLAM's rule, simplified for synchronous mapping (keyframe_due). A point is determined by two views in
        monocular mode but by one with depth, so a fresh RGB-D keyframe's points count from the start (counting
        only points seen twice left RGB-D with nothing to compare against: no keyframe until the longest interval).
        With `keyframe_view_overlap` set, RGB-D compares how much of the frame's depth the reference keyframe sees
        instead (view_overlap), so that a view the reference covers makes no keyframe however few points the dark
        frame matches (counting the reference's points made every 5 fps frame one). RGB-D also keyframes early when
        the tracking weakens against the reference (its points come from the depth, so a keyframe renews the map at
        once; monocular ones need parallax)."""
        ref_pts = self.map.keyframe_points(self._ref_kf)
        ref_tracked = int((self.map.points.n_obs[ref_pts] >= (1 if self.mode == "rgbd" else 2)).sum())
        overlap = None
        if self.mode == "rgbd":
            self._ref_best_inliers = max(self._ref_best_inliers, est.n_inliers)
            if kp_depth is not None and self.config.keyframe_view_overlap > 0:
                overlap = view_overlap(self.K, features.image_size, est.T_world_cam, self._ref_kf.T_world_cam,
                                       features.keypoints, kp_depth)
        return keyframe_due(t - self._last_kf_t, est.n_inliers, ref_tracked, self.config, self._ref_best_inliers,
                            est.from_depth, overlap)

    def _insert_keyframe(self, index: int, t: float, features: Features, kp_depth: np.ndarray | None,
                         est: FrameEstimate) -> None:
        """Make the frame a keyframe, then map it and close loops (inline, or beside the tracker)."""
        t0 = time.perf_counter()
        keypoints, point_ids, image_fixed = est.keypoints, est.point_ids, est.image_fixed
        followed = est.followed if est.followed is not None else PointTracks.empty()
        # on a keyframe the flow posed where the descriptors confirm few of the followed points (dark frames), new
        # points come from the followed candidates only: descriptor matches along epipolar lines there are mostly
        # look-alikes, and those that pass the parallax test lie too near, which shrank the monocular map
        flow_posed = est.followed is not None
        epipolar = not flow_posed or self._descriptor_share >= self.config.flow_descriptor_share
        made, X, young = self._triangulate_candidates(est.T_world_cam, flow_posed)
        n_detected, n_followed, n_made = len(features), len(followed), len(made)
        if n_followed or n_made:
            # what optical flow followed becomes keypoints of the keyframe (with the map point's or the first
            # keypoint's descriptor), so the keyframe observes it: bundle adjustment and culling see it
            made_descriptors = [self.map.keyframes[k].features.descriptors[i] for k, i in zip(made.kf_id, made.keypoint)]
            features = features.appended(
                np.concatenate([followed.uv, made.uv]),
                np.concatenate([self.map.points.descriptor[followed.point_ids],
                                np.array(made_descriptors).reshape(n_made, features.dim)]))
            keypoints = np.concatenate([keypoints, n_detected + np.arange(n_followed)])
            point_ids = np.concatenate([point_ids, followed.point_ids])
            m = n_followed + n_made
            if kp_depth is not None:
                kp_depth = np.concatenate([kp_depth, np.zeros(m, kp_depth.dtype)])
            if image_fixed is not None:
                image_fixed = np.concatenate([image_fixed, np.zeros(m, bool)])
        kf = self.map.add_keyframe(index, t, est.T_world_cam, features, kp_depth, pose_from_depth=est.from_depth)
        self.map.add_observations(kf, keypoints, point_ids)
        for kf_id in np.unique(made.kf_id):  # triangulated candidates: a point seen by its first keyframe and this
            rows = np.flatnonzero(made.kf_id == kf_id)
            ids = self.map.add_points(self.map.keyframes[kf_id], made.keypoint[rows], X[rows])
            self.map.add_observations(kf, n_detected + n_followed + rows, ids)
        if kp_depth is not None:  # image-fixed keypoints that were outvoted would only give the map more of them
            new = np.flatnonzero((kf.point_ids < 0) & (kp_depth > 0)
                                 & (True if image_fixed is None else ~image_fixed))
            X = transform(kf.T_world_cam, backproject(self.K, features.keypoints[new].astype(np.float64),
                                                      kp_depth[new]))
            self.map.add_points(kf, new, X)
        self._ref_kf = kf
        self._last_kf_t = t
        self._ref_best_inliers = 0
        self._record(FrameRecord(t, kf.id, np.eye(4), kf.local_scale))
        inserted_ms = (time.perf_counter() - t0) * 1e3
        with_image = self._image is not None
        self._map_keyframe(lambda: self._local_mapping(kf, epipolar, young, image_fixed, with_image, inserted_ms))

    def _local_mapping(self, kf: Keyframe, epipolar: bool, young: Candidates, image_fixed: np.ndarray | None,
                       with_image: bool, inserted_ms: float) -> dict[str, float]:
        """Local mapping and loop closure on the keyframe just inserted, and the tracking state that follows from
        the mapped keyframe (its pose, tracks, candidates); stage latencies in ms. Inline or beside the tracker
        (slam/mapping_thread.py)."""
        t0 = time.perf_counter()
        lat = {f"mapping_{k}": v for k, v in self._mapper.process_keyframe(kf, epipolar=epipolar).items()}
        t_cull = time.perf_counter()
        if self.config.keyframe_culling and self.mode == "rgbd":
            self._cull_keyframes(kf)
        lat["mapping_cull_keyframes"] = (time.perf_counter() - t_cull) * 1e3
        if with_image:
            self._candidates = self._new_candidates(kf, young, image_fixed)
        self._add_to_database(kf)
        t1 = time.perf_counter()
        loop = self._loops.process(kf) if self._loops is not None else None
        self._loop_closed = loop is not None and loop.accepted
        if self._loop_closed:
            self._after_map_moved()
        self._last_T = kf.T_world_cam.copy()
        if self.map.needs_compaction():  # no point id is held outside the map here: the tracks are re-read below
            self.map.compact()
        t2 = time.perf_counter()
        if self.config.heap_trim_keyframes and kf.id % self.config.heap_trim_keyframes == 0:
            release_free_heap()  # what the map's reallocations freed would stay resident (slam/heap.py)
            lat["mapping_heap_trim"] = (time.perf_counter() - t2) * 1e3
        self._tracks = self._keyframe_tracks(kf)
        lat["mapping"] = inserted_ms + (t1 - t0) * 1e3
        lat["loop"] = (t2 - t1) * 1e3
        return lat

    def _record(self, record: FrameRecord) -> None:
        """Keep a tracked frame's pose, indexed by its reference keyframe (for re-basing it if that one is culled)."""
        self._records_of.setdefault(record.ref_kf, []).append(len(self._records))
        self._records.append(record)

    def _record_pose(self, record: FrameRecord) -> np.ndarray:
        """T_world_cam of a recorded frame, following its reference keyframe (and that keyframe's scale)."""
        kf = self.map.keyframes[record.ref_kf]
        rel = record.T_ref_cam.copy()
        rel[:3, 3] *= kf.local_scale / record.ref_scale
        return kf.T_world_cam @ rel

    def _cull_keyframes(self, kf: Keyframe) -> None:
        """Cull kf's redundant covisible keyframes, except the first (the gauge), the newest ones (optical-flow
        candidates refer to their keypoints) and those of loops; their frames move to the parent keyframe."""
        c = self.config
        n = len(self.map.keyframes)
        protected = {0, *range(max(n - 1 - c.flow_candidate_keyframes, 0), n)}
        if self._loops is not None:
            protected |= {k for lc in self._loops.loops for k in (lc.match_kf, lc.query_kf)}
        culled = cull_keyframes(self.map, kf, protected, c.cull_min_observers, c.cull_redundant_share,
                                1 if self.mode == "rgbd" else 2)
        for gone in culled:
            parent = self.map.keyframes[gone.parent_id]
            for i in self._records_of.pop(gone.kf_id, []):
                r = self._records[i]
                T_parent_cam = invert(parent.T_world_cam) @ self._record_pose(r)
                self._records[i] = FrameRecord(r.t, parent.id, T_parent_cam, parent.local_scale)
                self._records_of.setdefault(parent.id, []).append(i)
            if self._database is not None:
                self._database.remove(gone.kf_id)
        self._n_culled += len(culled)

    def _after_map_moved(self) -> None:
        """Keep the motion model's last pose on the (moved) current reference keyframe's frame."""
        if self._last_T is not None and self._records:
            self._last_T = self._record_pose(self._records[-1])

    def _add_to_database(self, kf: Keyframe) -> None:
        if self._database is not None:
            self._database.add(kf.id, self.vocabulary.bow(kf.features.descriptors))
