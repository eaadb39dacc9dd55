"""Making a map: the first one, and after a loss, relocalisation in it or, failing that, a new one.

RGB-D starts from one frame, a point at every keypoint with depth; monocular from two views (essential matrix or
homography, ORB-SLAM's score ratio, parallax and triangulation checks), bundle-adjusted in a scratch map so a refusal
leaves the real map untouched. A mixin of slam.system.Slam: it works on the Slam's map, mapper, matcher and state.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from frontend.features import Features
from slam.bundle_adjustment import BundleOptions, bundle_adjust
from slam.geometry import backproject, transform
from slam.keyframing import FrameRecord
from slam.local_mapping import LocalMapper
from slam.map import Map
from slam.results import TrackingResult, TrackingState
from slam.two_view import TwoViewOptions, TwoViewReconstruction, reconstruct


RESTART_SCALE_AGREEMENT = 4.0  # largest factor between the motion model's and the depth's scale of a restarted map


@dataclass
class InitReference:
    index: int
    t: float
    features: Features



@dataclass
class LossAnchor:
    """The last tracked pose and velocity when tracking was lost: the constant-velocity model places a map restarted
    after the loss in the old map's frame (and, in monocular mode, its scale) until a loop closure ties them."""

    index: int
    T_world_cam: np.ndarray
    velocity: np.ndarray | None
    median_depth: float  # of the reference keyframe's points, in map units

    def predict(self, index: int) -> np.ndarray:
        if self.velocity is None:
            return self.T_world_cam.copy()
        return self.T_world_cam @ np.linalg.matrix_power(self.velocity, index - self.index)

    def travelled(self, start: int, end: int) -> float:
        """How far the motion model moves the camera from frame `start` to frame `end` (map units; 0 without one)."""
        if self.velocity is None:
            return 0.0
        return float(np.linalg.norm((np.linalg.inv(self.predict(start)) @ self.predict(end))[:3, 3]))


def _restart_scale(depth_scale: float, travelled: float, baseline: float) -> float:
    """A restarted monocular map's scale: the camera's speed carries over a short loss better than the scene's depth
    (after a corner the camera sees another wall: the depth link halved the map at two of SQ1 ELL's three restarts,
    docs/denoiser-dark.md "Loops on the dark laps"). The depth's scale stands where the motion model barely moved
    or the two disagree by over RESTART_SCALE_AGREEMENT (a camera that stopped before the loss)."""
    if travelled <= 0 or baseline <= 0:
        return depth_scale
    motion_scale = travelled / baseline
    ratio = motion_scale / depth_scale
    return motion_scale if 1 / RESTART_SCALE_AGREEMENT <= ratio <= RESTART_SCALE_AGREEMENT else depth_scale


class Initialisation:
    """Slam's initialisation: `_initialise` per frame until a map stands; `_relocalise` per frame after a loss, which
    may restart mapping in the old map's frame (`_initialise_rgbd` / `_initialise_mono` with a loss anchor)."""

    def _not_initialised(self, t: float, n_matches: int, lat: dict[str, float]) -> TrackingResult:
        return TrackingResult(t, None, TrackingState.NOT_INITIALISED, n_matches, 0, False, latency_ms=lat)

    def _initialise(self, index: int, t: float, features: Features, kp_depth: np.ndarray | None) -> TrackingResult:
        t0 = time.perf_counter()
        if self.mode == "rgbd":
            result = self._initialise_rgbd(index, t, features, kp_depth)
        else:
            result = self._initialise_mono(index, t, features)
        result.latency_ms["init"] = (time.perf_counter() - t0) * 1e3
        if result.state is TrackingState.OK:
            self._initialised_at = t
        return result

    def _initialise_rgbd(self, index: int, t: float, features: Features, kp_depth: np.ndarray | None,
                         T_world_cam: np.ndarray | None = None) -> TrackingResult:
        """A keyframe with a point at every keypoint that has depth, at the origin (or where a loss anchor says)."""
        c = self.config
        valid = np.flatnonzero(kp_depth > 0) if kp_depth is not None else np.zeros(0, np.int64)
        if len(valid) < c.init_min_depth_points:
            self.init_failure = f"{len(valid)} keypoints with valid depth, need {c.init_min_depth_points}"
            return self._not_initialised(t, 0, {})
        pose = np.eye(4) if T_world_cam is None else T_world_cam
        kf = self.map.add_keyframe(index, t, pose, features, kp_depth)
        X = backproject(self.K, features.keypoints[valid].astype(np.float64), kp_depth[valid])
        self.map.add_points(kf, valid, transform(pose, X))
        self._start_tracking(kf, index)
        self._add_to_database(kf)
        self.init_failure = ""
        return TrackingResult(t, kf.T_world_cam.copy(), TrackingState.OK, len(valid), len(valid), True,
                              initialised=True)

    def _initialise_mono(self, index: int, t: float, features: Features,
                         anchor: LossAnchor | None = None) -> TrackingResult:
        """Two-view initialisation against a reference frame kept until too few matches are left or agree on a
        motion (on dark denoised frames the wide search keeps finding chance matches long after the overlap is gone:
        a stale reference kept CLEAR-IR SQ2 ELL from initialising in 179 frames). The first map has view 0 at the
        origin and median depth `init_median_depth`; a map restarted after a loss is placed by the loss anchor's
        motion model, with the median depth the old map had there."""
        c = self.config
        if len(features) < c.init_min_features:
            self._init_ref = None
            self.init_failure = f"{len(features)} keypoints, need {c.init_min_features}"
            return self._not_initialised(t, 0, {})
        ref = self._init_ref
        if ref is None:
            self._init_ref = InitReference(index, t, features)
            self.init_failure = "only a reference frame so far: a monocular map needs a second view"
            return self._not_initialised(t, 0, {})
        pairs = self.matcher.match_guided(features.descriptors, features.keypoints, ref.features.descriptors,
                                          ref.features.keypoints.astype(np.float64), c.init_search_radius)
        if len(pairs) < c.init_min_matches:  # too little overlap left: start over from this frame
            self._init_ref = InitReference(index, t, features)
            self.init_failure = f"{len(pairs)} matches with the reference frame, need {c.init_min_matches}"
            return self._not_initialised(t, len(pairs), {})
        # pairs that kept their pixel carry no parallax, and the projector's pattern gives many: they only vote for
        # "no motion" (slam/tracking.py)
        moved = np.linalg.norm(features.keypoints[pairs[:, 0]] - ref.features.keypoints[pairs[:, 1]], axis=1)
        pairs = pairs[moved >= c.fixed_pattern_px]
        if len(pairs) < c.init_min_matches:
            self.init_failure = f"{len(pairs)} matches moved in the image since the reference, need {c.init_min_matches}"
            return self._not_initialised(t, len(pairs), {})
        x_ref = ref.features.keypoints[pairs[:, 1]]
        x_cur = features.keypoints[pairs[:, 0]]
        recon, refusal = reconstruct(self.K, x_ref, x_cur, TwoViewOptions(
            c.pixel_sigma, c.init_homography_ratio, c.init_min_parallax_deg, c.init_min_points))
        if recon is None:
            self.init_failure = refusal.reason
            if refusal.too_few_inliers:  # the matches within the search radius are mostly chance ones by now
                self._init_ref = InitReference(index, t, features)
            return self._not_initialised(t, len(pairs), {})
        structure = self._two_view_structure(ref, index, t, features, pairs[recon.match_index], recon)
        if structure is None:
            self._init_ref = InitReference(index, t, features)
            return self._not_initialised(t, len(pairs), {})
        T_0_1, X_0, kp_cur, kp_ref = structure
        if anchor is None:
            T_world_0, median_depth = np.eye(4), c.init_median_depth
        else:  # the new view rarely shares points with the old map: the scale comes from the motion model or depth
            T_world_0, median_depth = anchor.predict(ref.index), anchor.median_depth
        scale = median_depth / float(np.median(X_0[:, 2]))
        if anchor is not None and c.reinit_scale_from_motion:
            scale = _restart_scale(scale, anchor.travelled(ref.index, index), float(np.linalg.norm(T_0_1[:3, 3])))
        T_0_1[:3, 3] *= scale
        kf0 = self.map.add_keyframe(ref.index, ref.t, T_world_0, ref.features)
        kf1 = self.map.add_keyframe(index, t, T_world_0 @ T_0_1, features)
        ids = self.map.add_points(kf1, kp_cur, transform(T_world_0, X_0 * scale))
        self.map.add_observations(kf0, kp_ref, ids)
        # the two-view inliers are few on dark frames (~40): the pair's other keypoints are matched along their
        # epipolar lines too, as ORB-SLAM's local mapping does with the first two keyframes, or the next frame finds
        # too few of them to track
        self._mapper.triangulate_with(kf1, kf0)
        self._record(FrameRecord(kf0.t, kf0.id, np.eye(4), 1.0))
        self._add_to_database(kf0)
        self._start_tracking(kf1, index)
        self._add_to_database(kf1)
        self._init_ref = None
        self.init_failure = ""
        return TrackingResult(t, kf1.T_world_cam.copy(), TrackingState.OK, len(pairs), len(ids), True,
                              initialised=True)

    def _two_view_structure(self, ref: InitReference, index: int, t: float, features: Features,
                            pairs: np.ndarray, recon: TwoViewReconstruction,
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Bundle-adjust a two-view reconstruction in view 0's frame, in a scratch map so a refusal leaves the real
        map untouched: (T_0_1, points, current keypoints, reference keypoints) of the surviving points, or None."""
        c = self.config
        scratch = Map(features.dim, features.binary)
        kf0 = scratch.add_keyframe(ref.index, ref.t, np.eye(4), ref.features)
        kf1 = scratch.add_keyframe(index, t, recon.T_0_1, features)
        ids = scratch.add_points(kf1, pairs[:, 0], recon.points)
        scratch.add_observations(kf0, pairs[:, 1], ids)
        result = bundle_adjust(scratch, self.K, np.array([1]), np.array([0]), scratch.observation_rows(ids),
                               BundleOptions(c.pixel_sigma, 2 * c.ba_iterations))
        LocalMapper(scratch, self.K, c, self.matcher, rgbd=False).remove_outliers(result.outlier_rows)
        alive = scratch.alive_points()
        if len(alive) < c.init_min_points:
            self.init_failure = f"{len(alive)} points survive bundle adjustment, need {c.init_min_points}"
            return None
        keypoint_of = np.full((2, len(scratch.points)), -1, np.int64)
        for kf in (kf0, kf1):
            seen = np.flatnonzero(kf.point_ids >= 0)
            keypoint_of[kf.id, kf.point_ids[seen]] = seen
        return (kf1.T_world_cam.copy(), scratch.points.position[alive].copy(), keypoint_of[1, alive],
                keypoint_of[0, alive])

    def _relocalise(self, index: int, t: float, features: Features, kp_depth: np.ndarray | None) -> TrackingResult:
        """Place recognition against the map first; failing that (and if enabled), restart mapping here, placed by
        the motion model at the loss, so the sequence goes on being tracked where the old map does not reach."""
        t0 = time.perf_counter()
        if len(features) < self.config.min_tracked:
            return self._lost(index, t, features, None, {"relocalise": (time.perf_counter() - t0) * 1e3})
        n = self.config.reloc_candidates
        if self._database is not None:
            ids, _ = self._database.query(self.vocabulary.bow(features.descriptors), top=n)
        else:  # no place recognition: the most recent keyframes are the likeliest places
            ids = np.flatnonzero(self.map.kf_alive)[::-1][:n]
        found = self._tracker.relocalise(features, [self.map.keyframes[i] for i in ids])
        lat = {"relocalise": (time.perf_counter() - t0) * 1e3}
        if found is not None:
            est, kf = found
            self._n_relocalisations += 1
            self._ref_kf, self._ref_best_inliers = kf, 0
            self.state = TrackingState.OK
            self._anchor = self._init_ref = None
            return self._accept(index, t, features, kp_depth, est, lat, relocalised=True)
        if not self.config.reinitialise_when_lost or self._anchor is None:
            return self._lost(index, t, features, None, lat)
        t1 = time.perf_counter()
        if self.mode == "rgbd":
            result = self._initialise_rgbd(index, t, features, kp_depth, self._anchor.predict(index))
        else:
            result = self._initialise_mono(index, t, features, self._anchor)
        lat["reinitialise"] = (time.perf_counter() - t1) * 1e3
        if result.state is not TrackingState.OK:
            return self._lost(index, t, features, None, lat)
        self._n_reinitialisations += 1
        self._anchor = None
        result.latency_ms.update(lat)
        result.initialised, result.reinitialised = False, True
        return result
