"""Every threshold of the SLAM system in one typed place (defaults follow ORB-SLAM where it has one)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SlamConfig:
    # measurement model
    pixel_sigma: float = 1.0  # keypoint position noise (px); χ² gates scale with it

    # tracking
    search_radius: float = 15.0  # px around the constant-velocity prediction
    search_radius_no_motion: float = 40.0  # px when there is no velocity yet (after initialisation/relocalisation)
    refine_radius: float = 4.0  # px, second search of the local map from the refined pose
    pnp_reprojection_px: float = 4.0
    pnp_iterations: int = 100
    guided_min_inlier_share: float = 0.3  # fewer PnP inliers among the guided matches: match the local map unguided
    guided_min_inlier_drop: float = 0.25  # or fewer than this share of the previous frame's inliers: the same
    min_tracked: int = 15  # inliers below this: the frame is LOST (ORB-SLAM's 30 assumes ~1000 keypoints a frame)
    local_map_keyframes: int = 10  # reference keyframe + its best covisible ones
    max_view_angle_deg: float = 60.0  # a point is not searched when seen this far off its mean viewing direction
    # projector-fixed matches (slam/tracking.py): a keypoint matching one of the frame `fixed_pattern_interval_s`
    # before within this radius (the frame before at 5 fps; at 30 Hz the scene moves under 2 px a frame, and comparing
    # with the frame before marked most of it fixed), and optical flow drops tracks slower than that radius per interval
    fixed_pattern_px: float = 2.0
    fixed_pattern_interval_s: float = 0.2
    fixed_pattern_share: float = 0.3  # still share of the PnP inliers above which the moved matches are tried alone
    fixed_pattern_min_inliers: int = 20  # PnP inliers the moved matches need to outvote the still ones
    # optical flow (slam/optical_flow.py), monocular: the last frame's map points followed into this one (in RGB-D
    # the depth poses the frame, and the flow there measured worse: nine ELL runs' median 0.5 -> 3.3 % of path)
    optical_flow: bool = True
    flow_image_scale: float = 0.5  # the images are followed at this scale (faster, and a wider window)
    flow_window: int = 21  # px, Lucas-Kanade window at that scale; `slam run` sets each frontend's (slam/frontends.py)
    flow_levels: int = 2  # pyramid levels above it
    flow_max_forward_backward_px: float = 1.0
    flow_min_share: float = 0.5  # the followed pose stands if it keeps this share of the last frame's inliers
    flow_max_points: int = 450  # map points followed at most, spread over the image (slam/optical_flow.py); a clean
    # 640×480 frame sees ~700, whose Lucas-Kanade took 25 ms; the descriptors find the rest from the followed pose
    flow_candidates: int = 150  # keypoints without a map point followed at most (the strongest of each keyframe)
    flow_candidate_keyframes: int = 5  # a candidate not triangulated within this many keyframes is dropped
    flow_min_parallax_deg: float = 1.0
    flow_descriptor_share: float = 0.2  # a flow-posed keyframe triangulates descriptor matches too while the
    # descriptors also match at least this share of the flow-posed frames' points (a running mean: clean frames ~0.34,
    # denoised dark ones ~0.0), else it triangulates the followed candidates only
    flow_descriptor_smoothing: float = 0.3  # weight of the newest frame in that running mean, per this long (the
    flow_descriptor_smoothing_s: float = 0.2  # 5 fps frame; a 30 Hz frame weighs 0.058: frame_timing.weight_over)

    # keyframe decision
    # (in seconds, not frames: at 30 Hz a one-frame minimum made every dark frame a keyframe, with too little parallax
    # between them to triangulate; docs/robustness.md "Keyframes at 30 Hz". At 5 fps they are one and ten frames)
    keyframe_tracked_ratio: float = 0.8  # new keyframe when tracked points drop below this share of the reference's
    keyframe_min_interval_s: float = 0.2  # but not sooner after the last (ORB-SLAM's min frames, scaled by the rate)
    keyframe_weak_ratio: float = 0.25  # unless the frame keeps under this share of the most inliers a frame had
    # against the reference (RGB-D, ORB-SLAM2's: the depth renews the map before dark matches fade; docs/tracker-speed.md
    # "Fewer RGB-D keyframes")
    keyframe_max_interval_s: float = 2.0  # and at the latest this long after it
    # RGB-D, when set (0: off): a frame becomes one when under this share of its keypoints with depth lie in the
    # reference keyframe's view (in front of it, inside its image), instead of the tracked share of the reference's
    # points: dark 5 fps frames match 10-15 % of their keypoints even to the keyframe just before, so that rule (and
    # ORB-SLAM2's counts) held on every frame and every frame became a keyframe (2962 of 2973). 0.8 makes 4.6x fewer
    # keyframes and 6x fewer points on the laps stand-in, but closes no loops there and doubles 30 Hz FB's error
    # (0.2 -> 0.6 % of path), so it is off (docs/tracker-speed.md "Keyframes on a revisit")
    keyframe_view_overlap: float = 0.0
    keyframe_min_tracked: int = 15
    # keyframe culling (ORB-SLAM's): a keyframe goes when this share of its points is seen by this many others.
    # RGB-D maps only: in a monocular map a culled view leaves two-view points under-determined, and on the synthetic
    # SQ2 with an 8 % focal error the loops mid-lap went undetected (ATE 0.06 -> 0.19 m)
    keyframe_culling: bool = True
    cull_redundant_share: float = 0.9
    cull_min_observers: int = 3
    # every this many keyframes the C heap's free pages go back to the system (slam/heap.py); 0: never
    heap_trim_keyframes: int = 25

    # monocular initialisation
    init_min_features: int = 100
    init_min_matches: int = 50  # ORB-SLAM's 100 is for ~1000 keypoints; a 320×240 frame may have 150
    init_search_radius: float = 80.0
    init_homography_ratio: float = 0.45  # R_H = S_H / (S_H + S_F) above this selects the homography
    init_min_parallax_deg: float = 1.0
    init_min_points: int = 40
    init_median_depth: float = 1.0  # the monocular map's unit: median depth of the first keyframe

    # RGB-D (depth aligned to IR1)
    depth_scale: float = 0.001  # metres per depth unit
    min_depth: float = 0.1
    max_depth: float = 8.0
    init_min_depth_points: int = 100
    stereo_baseline: float = 0.095  # m, virtual stereo baseline of the depth factors (the D455's)
    depth_odometry: bool = True  # pose by point-to-plane ICP against the frame before (slam/depth_odometry.py)
    depth_feature_agreement: float = 0.8  # the ICP pose from the motion model stands if it keeps this share of the
    # last frame's inliers, and against ICP from the features' pose if it keeps this share of that one's
    free_motion_accel: float = 2.0  # m/s²: the motion model's guess is trusted to ½·a·dt² (1.1 mm at 30 Hz, 4 cm at
    # 5 fps): a prior on the coarse ICP levels' translation, and along what the depth leaves free weighed against the
    # features

    # local mapping
    triangulation_neighbours: int = 6
    min_parallax_deg: float = 1.0
    cull_found_ratio: float = 0.25
    ba_window: int = 7
    ba_max_fixed: int = 10
    ba_iterations: int = 5
    fuse_radius: float = 3.0

    # loop closure and relocalisation
    loop_closure: bool = True
    loop_min_keyframe_gap: int = 20  # candidates must be at least this many keyframes older
    loop_consistency: int = 3  # consecutive keyframes whose candidates agree
    loop_min_matches: int = 30
    loop_min_inliers: int = 30
    loop_ransac_iterations: int = 200
    loop_group_size: int = 2  # loops GNC refused are accepted together once this many agree pairwise (PCM)
    reloc_candidates: int = 5
    reloc_min_inliers: int = 30
    reinit_scale_from_motion: bool = True  # a monocular map restarted after a loss takes the motion model's speed
    # for its scale (False: the old map's median depth at the loss; slam/initialisation.py _restart_scale)
    reinitialise_when_lost: bool = True  # restart mapping at the motion model's pose when relocalisation fails
    global_ba_iterations: int = 10  # on finish() after a loop closure; 0 disables

