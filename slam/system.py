"""The SLAM system: initialisation, tracking, keyframes, local mapping, loop closure.

`Slam.process(t, features, depth, image)` runs the tracker on one frame and, when it makes a keyframe, local mapping
and loop closure: right away, or with `concurrent_mapping` in a thread beside the tracker that the next frame joins
before it reads the map (slam/mapping_thread.py; the same results either way). Ordinary frames are stored relative to their reference
keyframe, so every pose follows the keyframes when bundle adjustment or a loop closure moves them.

In monocular mode with the image, optical flow first follows the last frame's map points into this one (their pose
stands if it keeps half the last frame's inliers, else the descriptor tracker runs and the pose more points support
wins); a keyframe's keypoints without a map point are followed until a later keyframe sees them under enough
parallax, and those pairs make the new points of a flow-posed keyframe where the descriptors confirm few of its
points (slam/optical_flow.py).

In RGB-D mode a frame is first posed by depth odometry (ICP against the frame before, from the motion model), which
the projector keeps working in the dark; the features then only find their map points, and the pose stands if they
keep enough of the last frame's inliers. Otherwise the feature tracker runs as in monocular mode and ICP is retried
from its pose. An ICP pose beats the features' own, and ICP from their pose replaces the motion model's ICP pose
only where that one keeps clearly fewer of the features (docs/tracker-speed.md "Fewer RGB-D keyframes").

Making a map (slam/initialisation.py), keyframes (slam/keyframing.py) and running their mapping
(slam/mapping_thread.py) are mixins of Slam, sharing its state.
"""
from __future__ import annotations

import time
from array import array

import cv2
import numpy as np

from datasets.camera import Camera
from datasets.errors import InputError
from datasets.trajectory import Trajectory
from frontend.features import Features
from slam.bundle_adjustment import BundleOptions
from slam.config import SlamConfig
from slam.depth import depth_at_keypoints
from slam.depth_odometry import DepthOdometryOptions, DepthPyramid, align, depth_pyramid
from slam.frame_timing import RecentFrames, share_of, weight_over
from slam.geometry import adjoint, invert
from slam.global_bundle import global_bundle_adjust
from slam.initialisation import Initialisation, InitReference, LossAnchor
from slam.keyframing import FrameRecord, Keyframing
from slam.local_mapping import LocalMapper
from slam.loop_closing import LoopCloser
from slam.mapping_thread import ConcurrentMapping
from slam.map import Keyframe, Map
from slam.matcher import FrameMatcher, Matcher, NearestNeighbourMatcher
from slam.optical_flow import Candidates, PointTracks, follow, spread_subset
from slam.place_recognition import KeyframeDatabase
from slam.point_to_plane import load_compiled
from slam.pose_refinement import SubspacePrior
from slam.results import LoopClosure, SlamStats, StageLatency, TrackingResult, TrackingState
from slam.tracking import DepthPose, FrameEstimate, Tracker, image_fixed_keypoints
from slam.vocabulary import Vocabulary

MODES = ("mono", "rgbd")
TRACKER_STAGES = ("depth_pyramid", "depth_odometry", "image_fixed", "optical_flow", "local_map", "match", "pnp",
                  "refine", "search_local_map", "keyframe_decision")


class Slam(Initialisation, Keyframing, ConcurrentMapping):
    """Visual SLAM over per-frame Features; `mode` 'mono' (up to scale) or 'rgbd' (depth aligned to IR1, metric)."""

    def __init__(self, camera: Camera, mode: str = "mono", config: SlamConfig = SlamConfig(),
                 matcher: Matcher | None = None, vocabulary: Vocabulary | None = None,
                 concurrent_mapping: bool = False, frame_matcher: FrameMatcher | None = None):
        if mode not in MODES:
            raise InputError(f"slam: unknown mode {mode!r}; expected one of {', '.join(MODES)}")
        self.camera, self.mode, self.config = camera, mode, config
        self.matcher = matcher if matcher is not None else NearestNeighbourMatcher()
        self.frame_matcher = frame_matcher  # loop verification and relocalisation (None: `matcher` on descriptors)
        self.vocabulary = vocabulary
        self.K = camera.K
        if mode == "rgbd" and config.depth_odometry:
            load_compiled()
        self.state = TrackingState.NOT_INITIALISED
        self.map: Map | None = None
        self.init_failure = "no frames yet"
        self._frame_index = 0
        self._records: list[FrameRecord] = []
        self._records_of: dict[int, list[int]] = {}  # reference keyframe id -> indices into _records
        self._n_culled = 0
        self._init_ref: InitReference | None = None
        self._last_T: np.ndarray | None = None
        self._velocity: np.ndarray | None = None
        self._last_inliers = 0  # pose inliers of the last tracked frame (0: none since (re)initialisation or loss)
        self._ref_kf: Keyframe | None = None
        self._last_kf_t = 0.0  # stamp of the last keyframe
        self._ref_best_inliers = 0  # the most inliers a frame has had against the reference keyframe (RGB-D)
        self._latency: dict[str, array] = {}  # stage -> every frame's ms, packed (a long run keeps them all)
        self._init_mapping(concurrent_mapping)
        self._loop_closed = False  # whether the last keyframe's mapping closed a loop
        self._n_lost = 0
        self._n_relocalisations = 0
        self._n_reinitialisations = 0
        self._n_depth_posed = 0
        self._last_index, self._last_t = -1, 0.0
        self._earlier_features: RecentFrames[Features] = RecentFrames(config.fixed_pattern_interval_s)  # for
        # image-fixed keypoints
        self._previous_image: np.ndarray | None = None  # of the frame before, for optical flow
        self._image: np.ndarray | None = None  # of this frame
        self._tracks: PointTracks | None = None  # where the last tracked frame saw its map points
        self._candidates: Candidates | None = None  # keyframe keypoints without a point, followed to triangulate
        self._followed_at = -1  # the frame optical flow last moved the candidates to
        self._descriptor_share = 0.0  # running share of the flow-posed frames' points the descriptors also matched
        self._anchor: LossAnchor | None = None
        self._depth_pyramid: DepthPyramid | None = None  # of the frame before (RGB-D)
        self._pyramid: DepthPyramid | None = None  # of this frame
        self._initialised_at: float | None = None
        self._database: KeyframeDatabase | None = None
        self._loops: LoopCloser | None = None

    # ---- public API ------------------------------------------------------------------------------------------
    def process(self, t: float, features: Features, depth: np.ndarray | None = None,
                image: np.ndarray | None = None) -> TrackingResult:
        """Track one frame. In 'rgbd' mode `depth` is H×W uint16 aligned to IR1 (None: no depth this frame).
        `image`: the H×W uint8 image the features came from; with it, monocular tracking also follows the map points
        from the frame before by optical flow (None: descriptors only)."""
        self._check_input(features, depth, image)
        c = self.config
        if c.optical_flow and image is not None and self.mode == "mono":  # RGB-D: the depth poses the frame
            self._image = image if c.flow_image_scale == 1 else cv2.resize(
                image, None, fx=c.flow_image_scale, fy=c.flow_image_scale, interpolation=cv2.INTER_AREA)
        kp_depth, pyramid_ms = None, None
        if self.mode == "rgbd" and depth is not None:
            kp_depth = depth_at_keypoints(depth, features.keypoints, c.depth_scale, c.min_depth, c.max_depth)
            if c.depth_odometry:
                t0 = time.perf_counter()
                self._pyramid = depth_pyramid(depth.astype(np.float32) * np.float32(c.depth_scale), self.K)
                pyramid_ms = (time.perf_counter() - t0) * 1e3
        self._join_mapping()  # everything above is the frame's own; what follows reads the map
        self._check_descriptors(features)
        if self.map is None:
            self._create_map(features)
        index = self._frame_index
        self._frame_index += 1
        if self.state is TrackingState.NOT_INITIALISED:
            result = self._initialise(index, t, features, kp_depth)
        elif self.state is TrackingState.OK:
            result = self._track(index, t, features, kp_depth)
            if pyramid_ms is not None:
                result.latency_ms["depth_pyramid"] = pyramid_ms
        else:
            result = self._relocalise(index, t, features, kp_depth)
        self._earlier_features.add(t, features)
        self._previous_image, self._image = self._image, None
        self._depth_pyramid, self._pyramid = self._pyramid, None
        if result.state is TrackingState.LOST:
            self._n_lost += 1
        for stage, ms in result.latency_ms.items():
            self._latency.setdefault(stage, array("d")).append(ms)
        return result

    def finish(self) -> None:
        """End of sequence: a bounded global bundle adjustment when a loop closure has bent the map."""
        self._join_mapping()
        if self.map is None or self._loops is None or self.config.global_ba_iterations <= 0:
            return
        if not any(lc.accepted for lc in self._loops.loops):
            return
        t0 = time.perf_counter()
        kfs = np.flatnonzero(self.map.kf_alive)
        rows = self.map.observation_rows(self.map.alive_points())
        options = BundleOptions(self.config.pixel_sigma, self.config.global_ba_iterations,
                                self.config.stereo_baseline if self.mode == "rgbd" else None)
        result = global_bundle_adjust(self.map, self.K, kfs[1:], kfs[:1], rows, options)
        self._mapper.remove_outliers(result.outlier_rows)
        self._latency.setdefault("global_ba", array("d")).append((time.perf_counter() - t0) * 1e3)

    def trajectory(self) -> Trajectory:
        """Every tracked frame (lost and not-yet-initialised frames omitted), following the current keyframes."""
        self._join_mapping()
        if not self._records:
            return Trajectory(np.zeros(0), np.zeros((0, 4, 4)))
        poses = [self._record_pose(r) for r in self._records]
        return Trajectory(np.array([r.t for r in self._records]), np.stack(poses))

    def keyframe_trajectory(self) -> Trajectory:
        self._join_mapping()
        if self.map is None or not self.map.keyframes:
            return Trajectory(np.zeros(0), np.zeros((0, 4, 4)))
        kfs = sorted((k for k in self.map.keyframes if not k.culled), key=lambda k: k.t)
        return Trajectory(np.array([k.t for k in kfs]), np.stack([k.T_world_cam for k in kfs]))

    def map_points(self) -> np.ndarray:
        """N×3 world positions of the live map points."""
        self._join_mapping()
        if self.map is None:
            return np.zeros((0, 3))
        return self.map.points.position[self.map.points.alive].copy()

    @property
    def loop_closures(self) -> list[LoopClosure]:
        """Every verified loop (and external constraint) with its keyframe ids and whether GNC kept it."""
        self._join_mapping()
        return list(self._loops.loops) if self._loops is not None else []

    def add_loop_constraint(self, match_kf: int, query_kf: int, T_match_query: np.ndarray) -> LoopClosure:
        """An external relative-pose constraint between two keyframes (e.g. a recognised marker), checked by the same
        robust pose-graph optimisation as detected loops: it is applied only if consistent with the rest."""
        self._join_mapping()
        if self._loops is None:
            raise InputError("slam: loop constraints need a vocabulary and loop_closure enabled")
        n = len(self.map.keyframes)
        if not (0 <= match_kf < n and 0 <= query_kf < n) or match_kf == query_kf:
            raise InputError(f"slam: loop constraint between keyframes {match_kf} and {query_kf}; the map has {n}")
        culled = [k for k in (match_kf, query_kf) if self.map.keyframes[k].culled]
        if culled:
            raise InputError(f"slam: loop constraint on keyframe {culled[0]}, which was culled as redundant")
        loop = self._loops.add_loop(match_kf, query_kf, np.asarray(T_match_query, np.float64), 0, external=True)
        self._after_map_moved()
        return loop

    @property
    def stats(self) -> SlamStats:
        self._join_mapping()
        lat = {k: StageLatency(float(np.mean(v)), float(np.percentile(v, 95)), float(np.max(v)), len(v))
               for k, v in self._latency.items() if v}
        loops = self.loop_closures
        return SlamStats(
            n_frames=self._frame_index, n_tracked=len(self._records), n_lost=self._n_lost,
            n_relocalisations=self._n_relocalisations, n_reinitialisations=self._n_reinitialisations,
            n_keyframes=int(self.map.kf_alive.sum()) if self.map else 0, n_keyframes_culled=self._n_culled,
            n_map_points=int(self.map.points.alive.sum()) if self.map else 0,
            n_loops_accepted=sum(lc.accepted for lc in loops), n_loops_rejected=sum(not lc.accepted for lc in loops),
            initialised_at=self._initialised_at, latency=lat, n_depth_posed=self._n_depth_posed)

    # ---- set-up ----------------------------------------------------------------------------------------------
    def _check_input(self, features: Features, depth: np.ndarray | None, image: np.ndarray | None) -> None:
        size = (self.camera.width, self.camera.height)
        if image is not None and (image.dtype != np.uint8 or image.shape != size[::-1]):
            raise InputError(f"slam: the image is {image.dtype} {image.shape[1::-1]}, expected uint8 "
                             f"{size[0]}×{size[1]}")
        if tuple(features.image_size) != size:
            raise InputError(f"slam: features come from a {features.image_size[0]}×{features.image_size[1]} image but "
                             f"the camera is {size[0]}×{size[1]}")
        if depth is not None and self.mode == "rgbd" and depth.shape != (self.camera.height, self.camera.width):
            raise InputError(f"slam: depth image is {depth.shape[1]}×{depth.shape[0]}, expected IR1's "
                             f"{size[0]}×{size[1]}")

    def _check_descriptors(self, features: Features) -> None:
        if self.map is not None and (features.binary != (self.map.points.descriptor.dtype == np.uint8)
                                     or features.dim != self.map.points.descriptor.shape[1]):
            raise InputError("slam: descriptor type or size changed during the sequence")

    def _create_map(self, features: Features) -> None:
        self.map = Map(features.dim, features.binary)
        self._tracker = Tracker(self.map, self.K, self.config, self.matcher, self.frame_matcher)
        self._mapper = LocalMapper(self.map, self.K, self.config, self.matcher, self.mode == "rgbd")
        if self.vocabulary is not None:
            if self.vocabulary.binary != features.binary or self.vocabulary.descriptor_dim != features.dim:
                raise InputError("slam: the vocabulary was built for other descriptors than these features")
            self._database = KeyframeDatabase(self.vocabulary)
            if self.config.loop_closure:
                self._loops = LoopCloser(self.map, self.K, self.config, self.matcher, self._database,
                                         similarity_mode=self.mode == "mono", frame_matcher=self.frame_matcher)

    def _start_tracking(self, kf: Keyframe, index: int) -> None:
        self.state = TrackingState.OK
        self._last_T = kf.T_world_cam.copy()
        self._last_index, self._last_t = index, kf.t
        self._velocity = None
        self._ref_kf = kf
        self._last_kf_t = kf.t
        self._ref_best_inliers = 0
        self._record(FrameRecord(kf.t, kf.id, np.eye(4), kf.local_scale))
        self._tracks = self._keyframe_tracks(kf)
        self._candidates = self._new_candidates(kf, None) if self._image is not None else None
        self._followed_at = index

    # ---- tracking --------------------------------------------------------------------------------------------
    def _lost(self, index: int, t: float, features: Features, est: FrameEstimate | None,
              lat: dict[str, float]) -> TrackingResult:
        if self.state is TrackingState.OK:  # just lost: remember where the motion model was, for a restart
            ref_pts = self.map.keyframe_points(self._ref_kf)
            depths = (self.map.points.position[ref_pts] - self._ref_kf.centre) @ self._ref_kf.T_world_cam[:3, 2]
            self._anchor = LossAnchor(self._last_index, self._last_T.copy(), self._velocity,
                                       float(np.median(depths)) if len(depths) else self.config.init_median_depth)
            self._init_ref = InitReference(index, t, features) if self.mode == "mono" else None
        self.state = TrackingState.LOST
        self._velocity = None
        self._tracks = self._candidates = None
        self._last_inliers = 0
        n_matches, n_inliers = (est.n_matches, est.n_inliers) if est is not None else (0, 0)
        return TrackingResult(t, None, TrackingState.LOST, n_matches, n_inliers, False, latency_ms=lat)

    def _track(self, index: int, t: float, features: Features, kp_depth: np.ndarray | None) -> TrackingResult:
        c = self.config
        if len(features) < c.min_tracked:
            return self._lost(index, t, features, None, {})
        moving = self._velocity is not None
        T_pred = self._last_T @ self._velocity if moving else self._last_T
        lat: dict[str, float] = {}
        t0 = time.perf_counter()
        earlier = self._earlier_features.before(t)
        fixed = None if earlier is None else image_fixed_keypoints(earlier, features, self.matcher, c.fixed_pattern_px)
        lat["image_fixed"] = (time.perf_counter() - t0) * 1e3
        depth_predicted = self._depth_odometry(index, t, T_pred, T_pred, lat)
        est_predicted = None
        if depth_predicted is not None:  # the depth fixed the pose, if the features agree: they only find their map
            est_predicted = self._tracker.associate(features, depth_predicted, self._ref_kf, fixed)  # points and
            # weigh in on what the depth leaves free
            lat.update(est_predicted.latency_ms)
            if est_predicted.n_inliers >= max(c.min_tracked, c.depth_feature_agreement * self._last_inliers):
                return self._accept(index, t, features, kp_depth, est_predicted, lat, relocalised=False)
        est = self._follow(index, t, features, fixed, lat)
        if est is None or est.n_inliers < c.flow_min_share * self._last_inliers:  # the descriptors, as without images
            described = self._tracker.track(features, T_pred, self._ref_kf, c.search_radius if moving else
                                            c.search_radius_no_motion, image_fixed=fixed,
                                            previous_inliers=self._last_inliers)
            lat.update({k: lat.get(k, 0.0) + v for k, v in described.latency_ms.items()})
            if est is None or described.n_inliers > est.n_inliers:
                est = described
        # ICP again from the features' pose (the motion model missed a turn, or put ICP in a wrong minimum). That pose
        # keeps the features' guess along what the depth leaves free, and PnP fits its own pose best on noisy
        # matches, so it must beat the motion model's ICP pose as the features' pose once had to: the motion model's
        # keeps under `depth_feature_agreement` of its inliers. The features' own pose stands only without an ICP
        # pose: on few dark matches it fitted the projector's fixed pattern (the reference keyframe's pose) or
        # noise, which with an older reference held RGB-D still (docs/tracker-speed.md "Fewer RGB-D keyframes")
        icp = est_predicted
        depth = self._depth_odometry(index, t, est.T_world_cam, T_pred, lat) if est.n_inliers >= c.min_tracked \
            else None
        if depth is not None:
            est_depth = self._tracker.associate(features, depth, self._ref_kf, fixed)
            lat.update({k: lat.get(k, 0.0) + v for k, v in est_depth.latency_ms.items()})
            if icp is None or (est_depth.n_inliers >= c.min_tracked
                               and icp.n_inliers < c.depth_feature_agreement * est_depth.n_inliers):
                icp = est_depth
        if icp is not None:
            est = icp
        elif est.n_inliers < c.min_tracked:
            return self._lost(index, t, features, est, lat)
        return self._accept(index, t, features, kp_depth, est, lat, relocalised=False)

    def _follow(self, index: int, t: float, features: Features, fixed: np.ndarray | None,
                lat: dict[str, float]) -> FrameEstimate | None:
        """The pose from the last frame's map points followed by optical flow, which also moves the candidates on
        (None without both images, after a gap in tracking, or when too few points agree). A track must move as
        fast as the fixed-pattern radius per interval: 2 px a frame at 5 fps, a third of a pixel at 30 Hz."""
        if self._image is None or self._previous_image is None or self._tracks is None \
                or self._last_index != index - 1:
            return None
        c = self.config
        t0 = time.perf_counter()
        cand = self._candidates if self._candidates is not None else Candidates.empty()
        tracks = self._tracks.subset(spread_subset(self._tracks.uv, self.map.points.n_obs[self._tracks.point_ids],
                                                   c.flow_max_points, (self.camera.width, self.camera.height)))
        n = len(tracks)
        uv, keep = follow(self._previous_image, self._image, np.concatenate([tracks.uv, cand.uv]),
                          c.flow_window, c.flow_levels, c.flow_max_forward_backward_px,
                          c.fixed_pattern_px * share_of(t - self._last_t, c.fixed_pattern_interval_s), c.flow_image_scale)
        moved = np.flatnonzero(keep[n:])
        self._candidates = Candidates(uv[n:][moved], cand.kf_id[moved], cand.keypoint[moved])
        self._followed_at = index
        followed = PointTracks(uv[:n][keep[:n]], tracks.point_ids[keep[:n]])
        lat["optical_flow"] = (time.perf_counter() - t0) * 1e3
        est = self._tracker.track_followed(features, followed, self._ref_kf, fixed)
        if est is not None:
            lat.update({k: lat.get(k, 0.0) + v for k, v in est.latency_ms.items()})
        return est

    def _depth_odometry(self, index: int, t: float, T_guess: np.ndarray, T_pred: np.ndarray,
                        lat: dict[str, float]) -> DepthPose | None:
        """The pose by ICP against the frame before, from T_guess, with the motion model's prediction T_pred along
        what the geometry leaves free; None without depth on both frames, after a gap in tracking, or when ICP found
        too little overlap."""
        if self._pyramid is None or self._depth_pyramid is None or self._last_index != index - 1:
            return None
        t0 = time.perf_counter()
        options = DepthOdometryOptions(guess_accel=self.config.free_motion_accel)
        result = align(self._depth_pyramid, self._pyramid, invert(self._last_T) @ T_guess, options, t - self._last_t)
        lat["depth_odometry"] = lat.get("depth_odometry", 0.0) + (time.perf_counter() - t0) * 1e3
        if not result.ok:
            return None
        # T_cur_world = T_cur_ref·exp(−δ)·T_ref_world = exp(−Ad(T_cur_ref)·δ)·T_cur_world
        free = adjoint(invert(result.T_ref_cur)) @ result.free
        sigma = 0.5 * self.config.free_motion_accel * (t - self._last_t) ** 2
        return DepthPose(self._last_T @ result.T_ref_cur, SubspacePrior(free, invert(T_pred), sigma))

    def _accept(self, index: int, t: float, features: Features, kp_depth: np.ndarray | None, est: FrameEstimate,
                lat: dict[str, float], relocalised: bool) -> TrackingResult:
        """A frame tracked OK: update the motion model, decide on a keyframe, record the pose."""
        self._velocity = None if relocalised else invert(self._last_T) @ est.T_world_cam
        self._n_depth_posed += est.from_depth
        self._last_T = est.T_world_cam
        self._last_inliers = est.n_inliers
        previous_t, (self._last_index, self._last_t) = self._last_t, (index, t)
        self._tracks = est.tracks(features)
        if est.followed is not None and est.n_inliers:
            c = self.config
            a = weight_over(c.flow_descriptor_smoothing, t - previous_t, c.flow_descriptor_smoothing_s)
            self._descriptor_share += a * (len(est.keypoints) / est.n_inliers - self._descriptor_share)
        if self._followed_at != index:  # posed without optical flow (depth odometry, or no image): nothing moved them
            self._candidates = None
        t0 = time.perf_counter()
        make_kf = self._need_keyframe(t, est, features, kp_depth)
        lat["keyframe_decision"] = (time.perf_counter() - t0) * 1e3
        loop_closed: bool | None = False
        if make_kf:  # the result has the tracked pose: mapping (maybe still running) refines the keyframe's
            self._insert_keyframe(index, t, features, kp_depth, est)
            loop_closed = None if self._pending is not None else self._loop_closed
        else:
            ref = self._ref_kf
            self._record(FrameRecord(t, ref.id, invert(ref.T_world_cam) @ est.T_world_cam, ref.local_scale))
        return TrackingResult(t, est.T_world_cam.copy(), TrackingState.OK, est.n_matches, est.n_inliers, make_kf,
                              relocalised=relocalised, loop_closed=loop_closed, latency_ms=lat)

