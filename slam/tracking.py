"""Frame tracking against the local map, and relocalisation against keyframes after a loss.

Per frame (ORB-SLAM's Tracking, Mur-Artal et al. 2015, Sec. V): project the local map (reference keyframe and its
best covisible keyframes) into the predicted pose, guided matching within a radius, PnP RANSAC, motion-only BA, then a
second, tighter search of the local map from the refined pose and a final motion-only BA. All per-point work is
vectorised; the only loops are over the few passes.

The D455's projector is rigid with the camera, so what it paints (dots, the residue a denoiser leaves of them, the
edge of its field) stays where it was in the image whatever the camera does; such matches support "no motion" on
every frame. Keypoints that match a keypoint of the previous frame at the same pixel are marked image-fixed; when
many of the PnP inliers are, the other matches get a PnP of their own, and their motion wins if enough of them agree:
a camera that really stood still leaves only stray matches moving, and those do not agree on a pose.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from frontend.features import Features
from slam.config import SlamConfig
from slam.geometry import invert
from slam.local_mapping import visible_mask
from slam.map import Keyframe, Map
from slam.matcher import DescriptorFrameMatcher, FrameMatcher, Matcher
from slam.optical_flow import PointTracks
from slam.pose_refinement import CHI2_2D, SubspacePrior, pnp_ransac, refine_pose, reprojection_chi2


@dataclass
class FrameEstimate:
    T_world_cam: np.ndarray
    keypoints: np.ndarray  # indices of the frame's keypoints matched to map points (inliers)
    point_ids: np.ndarray
    n_matches: int
    latency_ms: dict[str, float] = field(default_factory=dict)
    image_fixed: np.ndarray | None = None  # per keypoint, when the image-fixed matches were outvoted: which they were
    from_depth: bool = False  # the pose came from depth odometry, the features only found their map points
    followed: PointTracks | None = None  # map points optical flow followed here that no keypoint matched (inliers)

    @property
    def n_inliers(self) -> int:
        """Map points that support the pose: matched to a keypoint, or followed by optical flow."""
        return len(self.keypoints) + (len(self.followed) if self.followed is not None else 0)

    def tracks(self, features: Features) -> PointTracks:
        """Where this frame saw its map points, for optical flow to follow them into the next frame."""
        seen = PointTracks(features.keypoints[self.keypoints].astype(np.float64), self.point_ids)
        if self.followed is None:
            return seen
        return PointTracks(np.concatenate([seen.uv, self.followed.uv]),
                           np.concatenate([seen.point_ids, self.followed.point_ids]))


def image_fixed_keypoints(previous: Features, current: Features, matcher: Matcher, px: float) -> np.ndarray:
    """Per keypoint of `current`: True where `previous` has a matching keypoint (descriptor threshold and ratio
    test) within `px` pixels of it."""
    pairs = matcher.match_guided(current.descriptors, current.keypoints, previous.descriptors,
                                 previous.keypoints.astype(np.float64), px)
    fixed = np.zeros(len(current), bool)
    fixed[pairs[:, 0]] = True
    return fixed


@dataclass(frozen=True)
class DepthPose:
    """A pose from depth odometry, with what it leaves to the features: the twists of T_cam_world ←
    exp(δ)·T_cam_world along which ICP kept its guess (e.g. sliding along a wall), and the motion model's prediction
    there with its standard deviation."""

    T_world_cam: np.ndarray
    free: SubspacePrior


class Tracker:
    def __init__(self, map_: Map, K: np.ndarray, config: SlamConfig, matcher: Matcher,
                 frame_matcher: FrameMatcher | None = None):
        """`frame_matcher` matches a lost frame to a candidate keyframe (default: `matcher` on descriptors)."""
        self.map, self.K, self.config, self.matcher = map_, K, config, matcher
        self.frame_matcher = frame_matcher or DescriptorFrameMatcher(matcher)
        self._cache_key: tuple[int, int, int] | None = None
        self._local: np.ndarray = np.zeros(0, np.int64)

    def local_map(self, ref: Keyframe) -> np.ndarray:
        """Point ids of the reference keyframe and its best covisible keyframes (cached until the map changes)."""
        key = (ref.id, self.map.version, len(self.map.points))
        if key != self._cache_key:
            neighbours, _ = self.map.covisible(ref)
            kfs = np.concatenate([[ref.id], neighbours[: self.config.local_map_keyframes - 1]]).astype(np.int64)
            self._local = self.map.local_points(kfs)
            self._cache_key = key
        return self._local[self.map.points.alive[self._local]]

    def _search(self, features: Features, T_world_cam: np.ndarray, pids: np.ndarray, radius: float,
                among: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Guided matches (keypoint index, point id) of the visible points, and the visible ids; `among`: only
        these keypoint indices may match."""
        P = self.map.points
        ok, uv = visible_mask(self.K, features.image_size, T_world_cam, P.position[pids], P.normal[pids],
                              self.config.max_view_angle_deg)
        vis = pids[ok]
        keys = np.arange(len(features)) if among is None else among
        pairs = self.matcher.match_guided(features.descriptors[keys], features.keypoints[keys], P.descriptor[vis],
                                          uv[ok], radius)
        return keys[pairs[:, 0]], vis[pairs[:, 1]], vis

    def _match_unguided(self, features: Features, pids: np.ndarray,
                        among: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Matches (keypoint index, point id) of the local map against the keypoints (`among` them), no prediction."""
        keys = np.arange(len(features)) if among is None else among
        pairs = self.matcher.match(features.descriptors[keys], self.map.points.descriptor[pids])
        return keys[pairs[:, 0]], pids[pairs[:, 1]]

    def track(self, features: Features, T_pred: np.ndarray, ref: Keyframe, radius: float,
              image_fixed: np.ndarray | None = None, previous_inliers: int = 0) -> FrameEstimate:
        """Pose of a frame near T_pred, tracked against the local map of `ref`; given the keypoints' `image_fixed`
        mask (image_fixed_keypoints), those matches are not allowed to outvote the ones that moved.
        `previous_inliers` (the last frame's count) tells a sudden collapse of the guided consensus: a missed turn.
        Latency per stage: every descriptor search counts as `match`, every PnP RANSAC as `pnp`, whichever branch
        ran it."""
        c, P = self.config, self.map.points
        lat = dict.fromkeys(("local_map", "match", "pnp", "refine", "search_local_map"), 0.0)
        uv = features.keypoints.astype(np.float64)

        def timed(stage, fn, *args, **kwargs):
            t = time.perf_counter()
            out = fn(*args, **kwargs)
            lat[stage] += (time.perf_counter() - t) * 1e3
            return out

        def pnp(kp, pt):
            return timed("pnp", pnp_ransac, self.K, P.position[pt], uv[kp], c.pnp_reprojection_px, c.pnp_iterations)

        pids = timed("local_map", self.local_map, ref)
        kp, pt, _ = timed("match", self._search, features, T_pred, pids, radius)
        if len(kp) < c.min_tracked:
            kp, pt, _ = timed("match", self._search, features, T_pred, pids, 2 * radius)
        unguided = len(kp) < c.min_tracked
        if unguided:  # the motion model is off (a sudden turn): match the local map unguided
            kp, pt = timed("match", self._match_unguided, features, pids)
        T_pnp, pnp_inliers = pnp(kp, pt)
        if not unguided and pnp_inliers.sum() < max(c.min_tracked, c.guided_min_inlier_share * len(kp),
                                                     c.guided_min_inlier_drop * previous_inliers):
            # guided matches that agree on no pose, or far fewer than a frame ago: a turn the motion model missed
            kp_u, pt_u = timed("match", self._match_unguided, features, pids)
            T_u, inliers_u = pnp(kp_u, pt_u)
            if inliers_u.sum() > pnp_inliers.sum():
                kp, pt, T_pnp, pnp_inliers = kp_u, pt_u, T_u, inliers_u
        fixed = (image_fixed is not None and T_pnp is not None
                 and image_fixed[kp][pnp_inliers].mean() >= c.fixed_pattern_share)
        if fixed:  # the moved keypoints alone, searched as widely as after a loss of the motion model
            moved = np.flatnonzero(~image_fixed)
            kp_m, pt_m, _ = timed("match", self._search, features, T_pred, pids,
                                  max(radius, c.search_radius_no_motion), among=moved)
            if len(kp_m) < c.min_tracked:  # a fast turn: unguided, as above
                kp_m, pt_m = timed("match", self._match_unguided, features, pids, among=moved)
            T_moved, moved_inliers = pnp(kp_m, pt_m)
            fixed = T_moved is not None and moved_inliers.sum() >= c.fixed_pattern_min_inliers
            if fixed:
                kp, pt, T_pnp, pnp_inliers = kp_m, pt_m, T_moved, moved_inliers
        start = T_pred
        if T_pnp is not None and pnp_inliers.sum() >= 10:  # refine on the consensus alone: a large block of
            start, kp, pt = T_pnp, kp[pnp_inliers], pt[pnp_inliers]  # outliers can pull Gauss-Newton into its basin
        T, inl = timed("refine", refine_pose, self.K, start, P.position[pt], uv[kp], c.pixel_sigma)
        t4 = time.perf_counter()
        kp2, pt2, visible = self._search(features, T, pids, c.refine_radius)
        if fixed:  # the second search must not bring the image-fixed matches back
            moved = ~image_fixed[kp2]
            kp2, pt2 = kp2[moved], pt2[moved]
        if len(kp2) >= max(inl.sum(), 6):
            T, inl2 = refine_pose(self.K, T, P.position[pt2], uv[kp2], c.pixel_sigma)
            kp, pt, inl = kp2, pt2, inl2
        P.n_visible[visible] += 1
        P.n_found[pt[inl]] += 1
        lat["search_local_map"] = (time.perf_counter() - t4) * 1e3
        return FrameEstimate(T, kp[inl], pt[inl], len(kp), lat, image_fixed=image_fixed if fixed else None)

    def track_followed(self, features: Features, followed: PointTracks, ref: Keyframe,
                       image_fixed: np.ndarray | None = None) -> FrameEstimate | None:
        """Pose from map points optical flow followed from the last frame (PnP RANSAC, motion-only BA), then the
        local map's keypoints matched from that pose and the pose refined on both; None when the followed points
        agree on fewer than `min_tracked`. A point a keypoint matched counts as that keypoint's (so a keyframe
        observes it); image-fixed keypoints take no part."""
        c, P = self.config, self.map.points
        t0 = time.perf_counter()
        followed = followed.subset(np.flatnonzero(P.alive[followed.point_ids]))
        X = P.position[followed.point_ids]
        T, inliers = pnp_ransac(self.K, X, followed.uv, c.pnp_reprojection_px, c.pnp_iterations)
        if T is None or inliers.sum() < c.min_tracked:
            return None
        consensus = np.flatnonzero(inliers)
        T, inl = refine_pose(self.K, T, X[consensus], followed.uv[consensus], c.pixel_sigma)
        followed = followed.subset(consensus[inl])
        t1 = time.perf_counter()
        pids = self.local_map(ref)
        among = None if image_fixed is None else np.flatnonzero(~image_fixed)
        kp, pt, visible = self._search(features, T, pids, c.refine_radius, among=among)
        chi2, z = reprojection_chi2(self.K, invert(T), P.position[pt], features.keypoints[kp].astype(np.float64),
                                    c.pixel_sigma)
        agree = (chi2 < CHI2_2D) & (z > 0)  # only keypoints the followed pose explains join its refinement
        kp, pt = kp[agree], pt[agree]
        followed = followed.subset(np.flatnonzero(~np.isin(followed.point_ids, pt)))
        n = len(followed)
        T, inl = refine_pose(self.K, T, np.concatenate([P.position[followed.point_ids], P.position[pt]]),
                             np.concatenate([followed.uv, features.keypoints[kp].astype(np.float64)]), c.pixel_sigma)
        followed, kp, pt = followed.subset(np.flatnonzero(inl[:n])), kp[inl[n:]], pt[inl[n:]]
        P.n_visible[visible] += 1
        P.n_found[pt] += 1
        P.n_found[followed.point_ids] += 1
        lat = {"pnp": (t1 - t0) * 1e3, "search_local_map": (time.perf_counter() - t1) * 1e3}
        return FrameEstimate(T, kp, pt, len(kp) + len(consensus), lat, image_fixed=image_fixed, followed=followed)

    def associate(self, features: Features, depth: DepthPose, ref: Keyframe,
                  image_fixed: np.ndarray | None = None) -> FrameEstimate:
        """Map points matched to the keypoints at a pose from depth odometry: one tight guided search and a χ² gate.
        The pose stays what the depth says, except along what the depth leaves free: there a motion-only BA weighs
        the matches against the motion model's prediction, each by its information. Neither alone will do: a guess
        kept frame after frame carries a wrong speed on forever, and dark matches hardly see some free directions
        (sliding along a far wall while turning to face it moves the image by a quarter pixel a centimetre).
        Image-fixed keypoints (image_fixed_keypoints) take no part, and the estimate carries them so no map point is
        made of them."""
        c, P = self.config, self.map.points
        t0 = time.perf_counter()
        pids = self.local_map(ref)
        t1 = time.perf_counter()
        among = None if image_fixed is None else np.flatnonzero(~image_fixed)
        T_world_cam = depth.T_world_cam
        kp, pt, visible = self._search(features, T_world_cam, pids, c.refine_radius, among=among)
        uv = features.keypoints[kp].astype(np.float64)
        if depth.free.basis.shape[1] and len(kp) >= c.min_tracked:
            T_world_cam, _ = refine_pose(self.K, T_world_cam, P.position[pt], uv, c.pixel_sigma, within=depth.free)
        chi2, z = reprojection_chi2(self.K, invert(T_world_cam), P.position[pt], uv, c.pixel_sigma)
        inl = (chi2 < CHI2_2D) & (z > 0)
        P.n_visible[visible] += 1
        P.n_found[pt[inl]] += 1
        lat = {"local_map": (t1 - t0) * 1e3, "search_local_map": (time.perf_counter() - t1) * 1e3}
        return FrameEstimate(T_world_cam.copy(), kp[inl], pt[inl], len(kp), lat, image_fixed=image_fixed,
                             from_depth=True)

    def relocalise(self, features: Features, candidates: list[Keyframe]) -> tuple[FrameEstimate, Keyframe] | None:
        """Match the frame against each candidate keyframe's points, PnP, then track that keyframe's local map."""
        c, P = self.config, self.map.points
        uv = features.keypoints.astype(np.float64)
        for kf in candidates:
            kp_kf = np.flatnonzero(kf.point_ids >= 0)
            pairs = self.frame_matcher.match_frames(features, kf.features.subset(kp_kf))
            if len(pairs) < 15:
                continue
            pt = kf.point_ids[kp_kf[pairs[:, 1]]]
            T, inl = pnp_ransac(self.K, P.position[pt], uv[pairs[:, 0]], c.pnp_reprojection_px, 4 * c.pnp_iterations)
            if T is None or inl.sum() < 10:
                continue
            T, inl = refine_pose(self.K, T, P.position[pt], uv[pairs[:, 0]], c.pixel_sigma)
            if inl.sum() < 10:
                continue
            est = self.track(features, T, kf, 2 * c.refine_radius)
            if est.n_inliers >= c.reloc_min_inliers:
                return est, kf
        return None
