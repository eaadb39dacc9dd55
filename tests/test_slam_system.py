"""End-to-end SLAM on a synthetic world without images: landmarks on the walls and floor of a room, features from
projecting them (pixel noise, spurious keypoints, descriptor noise), camera paths from datasets.sim.trajectories."""
import copy
import dataclasses

import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.errors import InputError
from datasets.sim.trajectories import decimate, make_trajectory
from frontend.features import Features
from slam.config import SlamConfig
from slam.evaluation import ate, path_length
from slam.geometry import se3_exp
from slam.pipeline import loop_records
from slam.results import TrackingState
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import TRACKER_STAGES, Slam
from slam.vocabulary import build_vocabulary

CAM = D455_IR_640
CENTRE, HALF, TARGET = np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5])
SENSOR = SensorModel(max_features=250)
EVERY = 6  # 30 fps paths at 5 fps keep the tests fast


@pytest.fixture(scope="module")
def world():
    return make_room(n_landmarks=1500, seed=2)


@pytest.fixture(scope="module")
def vocabulary():
    """Trained on another room and path than the ones tested, as a shipped vocabulary would be."""
    other = make_room(n_landmarks=1500, seed=11)
    path = decimate(make_trajectory("sq1", CENTRE, HALF, TARGET, seed=5), 15)
    sets = [f.features.descriptors for f in sequence(other, CAM, path, SENSOR, seed=9)]
    return build_vocabulary(sets, k=128, seed=0, iterations=10, max_samples=6000)


def run(world, seq, mode, vocabulary=None, config=SlamConfig(), sensor=SENSOR, sensor_camera=CAM,
        features_hook=None, poses_hook=None):
    gt = decimate(make_trajectory(seq, CENTRE, HALF, TARGET, seed=1), EVERY)
    if poses_hook is not None:
        gt = poses_hook(gt)
    slam = Slam(CAM, mode, config, vocabulary=vocabulary)
    results = []
    for i, frame in enumerate(sequence(world, sensor_camera, gt, sensor, seed=3, with_depth=mode == "rgbd")):
        features = features_hook(i, frame.features) if features_hook else frame.features
        results.append(slam.process(frame.t, features, frame.depth))
    slam.finish()
    return slam, gt, results


def first_ok(results):
    return next(i for i, r in enumerate(results) if r.state is TrackingState.OK)


@pytest.mark.slow
def test_monocular_sq1_initialises_and_tracks_the_whole_lap(world):
    slam, gt, results = run(world, "sq1", "mono")
    start = first_ok(results)
    assert results[start].initialised and start < 15
    assert all(r.state is TrackingState.OK and r.T_world_cam is not None for r in results[start:])
    assert all(r.state is TrackingState.NOT_INITIALISED and r.T_world_cam is None for r in results[:start])
    traj = slam.trajectory()
    assert len(traj) == len(results) - start + 1  # the initialisation reference frame gets a pose too
    err = ate(gt, traj, "sim3").stats.rmse
    assert err < 0.01 * path_length(gt)
    st = slam.stats
    assert 10 < st.n_keyframes < len(results) / 2 and st.n_map_points > 500
    assert len(slam.keyframe_trajectory()) == st.n_keyframes
    assert slam.map_points().shape == (st.n_map_points, 3)
    tracker_ms = sum(st.latency[s].mean_ms for s in TRACKER_STAGES if s in st.latency)
    assert tracker_ms < 30
    # all but the initialisation reference, culled or not
    assert sum(r.is_keyframe for r in results) == st.n_keyframes + st.n_keyframes_culled - 1


def test_monocular_initialisation_also_triangulates_along_epipolar_lines(world):
    """Only the pairs two-view RANSAC kept make the first points; the two keyframes' other keypoints are then matched
    along their epipolar lines (ORB-SLAM hands both to local mapping). Here the initial search is held to 12 px, so
    it finds only the pairs that moved least: the map starts with the others too."""
    slam = Slam(CAM, "mono", SlamConfig(init_search_radius=12.0))
    gt = decimate(make_trajectory("sq1", CENTRE, HALF, TARGET, seed=1), EVERY)
    for frame in sequence(world, CAM, gt, SENSOR, seed=3):
        result = slam.process(frame.t, frame.features)
        if result.initialised:
            break
    assert result.initialised
    assert slam.stats.n_map_points > 2 * result.n_inliers, (slam.stats.n_map_points, result.n_inliers)


def distance_to_room(world, X):
    """Distance of each point to the nearest wall or the floor."""
    walls = np.minimum(np.abs(X[:, :2] - world.room_min[:2]), np.abs(world.room_max[:2] - X[:, :2])).min(1)
    return np.minimum(walls, np.abs(X[:, 2] - world.room_min[2]))


@pytest.mark.slow
def test_rgbd_sq1_is_metric(world):
    slam, gt, results = run(world, "sq1", "rgbd")
    assert results[0].state is TrackingState.OK and results[0].initialised
    assert all(r.state is TrackingState.OK for r in results)
    traj = slam.trajectory()
    rigid = ate(gt, traj, "se3")
    assert rigid.stats.rmse < 0.03
    assert ate(gt, traj, "sim3").alignment.scale == pytest.approx(1.0, abs=0.02)
    # the map, moved into the world frame by the same rigid alignment, lies on the room's walls and floor
    al = rigid.alignment
    X = slam.map_points() @ al.R.T + al.t
    off_surface = distance_to_room(world, X)
    assert np.median(off_surface) < 0.025 and np.percentile(off_surface, 75) < 0.05


def test_no_parallax_does_not_initialise(world):
    def spin_in_place(gt):  # the SQ1 rotations at a fixed position: pure rotation, no baseline
        poses = gt.poses.copy()
        poses[:, :3, 3] = poses[0, :3, 3]
        return dataclasses.replace(gt, poses=poses)

    slam, _, results = run(world, "sq1", "mono", poses_hook=spin_in_place)
    assert all(r.state is TrackingState.NOT_INITIALISED for r in results)
    assert len(slam.trajectory()) == 0 and slam.stats.initialised_at is None
    assert slam.init_failure  # says why (parallax, ambiguous decomposition, ...)


def test_random_features_do_not_initialise(world):
    rng = np.random.default_rng(0)

    def scramble(i, f):
        d = rng.normal(size=f.descriptors.shape).astype(np.float32)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        kp = rng.uniform(0, [CAM.width - 1, CAM.height - 1], f.keypoints.shape).astype(np.float32)
        return Features(kp, f.scores, d, False, f.image_size)

    gt = decimate(make_trajectory("sq1", CENTRE, HALF, TARGET, seed=1), EVERY)
    slam = Slam(CAM, "mono")
    for i, frame in zip(range(40), sequence(world, CAM, gt, SENSOR, seed=3)):
        assert slam.process(frame.t, scramble(i, frame.features)).state is TrackingState.NOT_INITIALISED
    assert "matches" in slam.init_failure


@pytest.mark.slow
@pytest.mark.parametrize("mode, use_vocabulary", [("mono", True), ("rgbd", False)])
def test_lost_then_relocalised(world, vocabulary, mode, use_vocabulary):
    blank = range(45, 52)

    def blackout(i, f):
        return Features.empty(f.dim, f.binary, f.image_size) if i in blank else f

    slam, gt, results = run(world, "sq1", mode, vocabulary if use_vocabulary else None, features_hook=blackout)
    assert all(results[i].state is TrackingState.LOST and results[i].T_world_cam is None for i in blank)
    back = next(i for i in range(blank[-1] + 1, len(results)) if results[i].state is TrackingState.OK)
    assert results[back].relocalised and back <= blank[-1] + 3
    assert all(r.state is TrackingState.OK for r in results[back:])
    assert slam.stats.n_relocalisations == 1 and slam.stats.n_lost == len(blank) + back - blank[-1] - 1
    traj = slam.trajectory()
    assert not np.isin(gt.t[list(blank)], traj.t).any()
    assert ate(gt, traj, "sim3" if mode == "mono" else "se3").stats.rmse < 0.01 * path_length(gt)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["mono", "rgbd"])
def test_a_loss_relocalisation_cannot_recover_restarts_mapping_in_the_old_frame(world, mode):
    """After a blackout the room looks different (every descriptor negated, as if the lighting changed): the old map
    cannot be recognised, so mapping restarts, placed by the motion model, and the lap goes on being tracked."""
    blank = range(45, 48)

    def relit(i, f):
        if i in blank:
            return Features.empty(f.dim, f.binary, f.image_size)
        return Features(f.keypoints, f.scores, -f.descriptors, False, f.image_size) if i > blank[-1] else f

    slam, gt, results = run(world, "sq1", mode, features_hook=relit)
    back = next(i for i in range(blank[-1] + 1, len(results)) if results[i].state is TrackingState.OK)
    assert results[back].reinitialised and not results[back].relocalised and back <= blank[-1] + 4
    assert all(r.state is TrackingState.OK for r in results[back:])
    assert slam.stats.n_reinitialisations == 1 and slam.stats.n_relocalisations == 0
    # one trajectory in one frame: the restarted part continues the old one (monocular: with the scale carried over
    # by the scene's depth)
    err = ate(gt, slam.trajectory(), "sim3" if mode == "mono" else "se3").stats.rmse
    assert err < 0.03 * path_length(gt)  # a restarted map left at the origin: 12-13%

    stuck, _, stuck_results = run(world, "sq1", mode, config=SlamConfig(reinitialise_when_lost=False),
                                  features_hook=relit)
    assert all(r.state is TrackingState.LOST for r in stuck_results[blank[0]:])
    assert stuck.stats.n_reinitialisations == 0


@pytest.fixture(scope="module")
def drifting_sq2(world, vocabulary):
    """SQ2 seen through a camera whose focal length is 2% longer than calibrated: the odometry drifts (each turn
    comes out too large), so the second lap starts off the first; with and without loop closure."""
    true_cam = dataclasses.replace(CAM, fx=CAM.fx * 1.02, fy=CAM.fy * 1.02)
    closed = run(world, "sq2", "mono", vocabulary, sensor_camera=true_cam)
    open_ = run(world, "sq2", "mono", None, sensor_camera=true_cam)  # no vocabulary: no loop closure
    return closed, open_


@pytest.mark.slow
def test_loop_closure_removes_drift_on_sq2(drifting_sq2):
    (slam, gt, results), (slam_open, _, _) = drifting_sq2
    err_open = ate(gt, slam_open.trajectory(), "sim3").stats.rmse
    err_closed = ate(gt, slam.trajectory(), "sim3").stats.rmse
    assert err_open > 0.1  # the injected drift is real
    assert err_closed < 0.3 * err_open
    accepted = [lc for lc in slam.loop_closures if lc.accepted]
    assert accepted and all(lc.query_kf - lc.match_kf >= SlamConfig().loop_min_keyframe_gap for lc in accepted)
    assert any(r.loop_closed for r in results) and slam_open.loop_closures == []
    records = loop_records(slam, gt, "mono")  # what the run report lists
    assert [r.accepted for r in records] == [lc.accepted for lc in slam.loop_closures]
    assert all(r.rotation_error_deg < 2.0 and r.translation_error_m is None for r in records if r.accepted)


@pytest.mark.slow
def test_false_loops_are_rejected(drifting_sq2):
    slam, gt, _ = copy.deepcopy(drifting_sq2[0])
    before = ate(gt, slam.trajectory(), "sim3").stats.rmse
    kf = slam.keyframe_trajectory()
    ids = np.flatnonzero(slam.map.kf_alive)  # the keyframes left, in the trajectory's order
    centres = np.stack([gt.poses[np.argmin(np.abs(gt.t - t)), :3, 3] for t in kf.t])
    rng = np.random.default_rng(4)
    injected = 0
    while injected < 5:  # random wrong relative poses between keyframes that are far apart
        a, b = sorted(rng.integers(0, len(kf), 2))
        if b - a < 20 or np.linalg.norm(centres[a] - centres[b]) < 1.0:
            continue
        wrong = se3_exp(np.r_[rng.normal(0, 0.5, 3), rng.normal(0, 1.0, 3)])
        assert not slam.add_loop_constraint(int(ids[a]), int(ids[b]), wrong).accepted
        injected += 1
    after = ate(gt, slam.trajectory(), "sim3").stats.rmse
    assert after < 1.05 * before + 0.002
    wrong = [r for r in loop_records(slam, gt, "mono") if r.external]
    assert len(wrong) == 5 and all(r.rotation_error_deg > 5.0 for r in wrong)
    loops = slam.loop_closures
    assert sum(lc.external and not lc.accepted for lc in loops) == 5
    assert all(lc.accepted for lc in loops if not lc.external) == all(
        lc.accepted for lc in drifting_sq2[0][0].loop_closures)
    # a constraint on a keyframe culled as redundant is refused by name and leaves the graph as it was
    a, b = int(ids[2]), int(ids[30])
    slam.map.cull_keyframe(a, int(ids[1]))
    with pytest.raises(InputError, match=f"keyframe {a}, which was culled"):
        slam.add_loop_constraint(a, b, np.eye(4))
    assert len(slam.loop_closures) == len(loops)


@pytest.mark.slow
def test_loops_that_agree_pairwise_close_what_gnc_refuses(world, vocabulary):
    """A focal length 8% off: by the second lap the monocular odometry has drifted so far that GNC refuses every
    true loop on its own; the loops agree with each other round short cycles, and accepted together they remove it."""
    true_cam = dataclasses.replace(CAM, fx=CAM.fx * 1.08, fy=CAM.fy * 1.08)
    errors = {}
    for group in (2, 10**6):  # pairwise consistency on, and off (no group is ever that large)
        slam, gt, _ = run(world, "sq2", "mono", vocabulary, config=SlamConfig(loop_group_size=group),
                          sensor_camera=true_cam)
        errors[group] = ate(gt, slam.trajectory(), "sim3").stats.rmse
        if group == 2:
            assert sum(lc.accepted for lc in slam.loop_closures) >= 2
        else:
            assert len(slam.loop_closures) > 10 and not any(lc.accepted for lc in slam.loop_closures)
    assert errors[2] < 0.1 * errors[10**6], errors


def test_binary_descriptors_track(world):
    sensor = dataclasses.replace(SENSOR, binary=True)
    slam, gt, results = run(world, "fb", "mono", sensor=sensor)
    start = first_ok(results)
    assert all(r.state is TrackingState.OK for r in results[start:])
    assert ate(gt, slam.trajectory(), "sim3").stats.rmse < 0.02 * path_length(gt)


def test_user_errors_are_input_errors(world, vocabulary):
    with pytest.raises(InputError, match="mode"):
        Slam(CAM, "stereo")
    frame = next(sequence(world, CAM, decimate(make_trajectory("sq1", CENTRE, HALF, TARGET), 30), SENSOR))
    small = Features(frame.features.keypoints, frame.features.scores, frame.features.descriptors, False, (320, 240))
    with pytest.raises(InputError, match="320×240"):
        Slam(CAM, "mono").process(0.0, small)
    with pytest.raises(InputError, match="depth image"):
        Slam(CAM, "rgbd").process(0.0, frame.features, np.zeros((240, 320), np.uint16))
    with pytest.raises(InputError, match="the image is"):  # the image optical flow follows must be the features'
        Slam(CAM, "mono").process(0.0, frame.features, None, np.zeros((240, 320), np.uint8))
    with pytest.raises(InputError, match="the image is"):
        Slam(CAM, "mono").process(0.0, frame.features, None, np.zeros((CAM.height, CAM.width), np.float32))
    binary = dataclasses.replace(vocabulary, binary=True, descriptor_dim=32)
    with pytest.raises(InputError, match="vocabulary"):
        Slam(CAM, "mono", vocabulary=binary).process(0.0, frame.features)
    slam = Slam(CAM, "mono")
    slam.process(0.0, frame.features)
    with pytest.raises(InputError, match="vocabulary"):
        slam.add_loop_constraint(0, 1, np.eye(4))


def projector_fixed(n: int, dim: int, seed: int = 7):
    """A features hook adding n keypoints that never move in the image (what the projector paints), each with its
    own descriptor and the same detector noise as the scene's."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([20, 20], [CAM.width - 20, CAM.height - 20], (n, 2)).astype(np.float32)
    desc = rng.standard_normal((n, dim)).astype(np.float32)

    def hook(i, f):
        noisy = desc + 0.3 / np.sqrt(dim) * rng.standard_normal(desc.shape).astype(np.float32)
        noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
        jitter = xy + 0.3 * rng.standard_normal(xy.shape).astype(np.float32)
        return Features(np.vstack([f.keypoints, jitter]), np.r_[f.scores, np.full(n, f.scores.min())],
                        np.vstack([f.descriptors, noisy]), f.binary, f.image_size)
    return hook


@pytest.mark.slow
def test_features_fixed_in_the_image_do_not_hold_the_camera_still(world):
    """More image-fixed keypoints than scene ones, with depth: with the check the RGB-D feature tracker follows the
    scene, without it the image-fixed matches win and the estimate barely moves (the failure seen on denoised dark
    IR); with depth odometry too (the default), it follows the scene as well."""
    results = {}
    for label, config in (("on", SlamConfig(depth_odometry=False)),
                          ("off", SlamConfig(depth_odometry=False, fixed_pattern_share=2.0)),
                          ("with depth odometry", SlamConfig())):
        slam, gt, _ = run(world, "sq1", "rgbd", config=config, features_hook=projector_fixed(400, 256))
        result = ate(gt, slam.trajectory(), "se3")
        results[label] = (result.stats.rmse, path_length(result.aligned) / path_length(result.gt))
    for label in ("on", "with depth odometry"):
        assert results[label][0] < 0.01 * path_length(gt) and 0.95 < results[label][1] < 1.05, results
    assert results["off"][1] < 0.25, results


@pytest.mark.slow
def test_the_depth_pose_stands_against_noisy_features(world):
    """Features as poor as denoised dark IR (3 px noise, 40 % outliers): PnP fits its own pose best, so an ICP pose
    keeps fewer of its inliers though it is the better one. The ICP pose stands on every frame that has one, and
    the error is well under the features' own (depth odometry off), the mean over three sequences."""
    poor = SensorModel(max_features=250, pixel_noise=3.0, descriptor_noise=0.8, outlier_fraction=0.4)
    gt = decimate(make_trajectory("sq1", CENTRE, HALF, TARGET, seed=1), EVERY)
    rmse = {}
    for odometry in (True, False):
        for seed in (3, 4, 5):  # one run is an anecdote: a different draw in one corner changes the rest
            slam = Slam(CAM, "rgbd", SlamConfig(depth_odometry=odometry))
            results = [slam.process(f.t, f.features, f.depth) for f in sequence(world, CAM, gt, poor, seed=seed,
                                                                                 with_depth=True)]
            assert sum(r.state is TrackingState.OK for r in results) >= 0.9 * len(results)
            rmse.setdefault(odometry, []).append(ate(gt, slam.trajectory(), "se3").stats.rmse)
            if odometry:
                assert slam.stats.n_depth_posed >= slam.stats.n_tracked - 2  # the first frame has no ICP pose
    assert np.mean(rmse[True]) < 0.5 * np.mean(rmse[False]), rmse


def test_monocular_initialisation_ignores_pairs_fixed_in_the_image(world):
    """Image-fixed pairs outnumber the scene's and have no parallax: left in, they make every attempt fail."""
    slam, gt, results = run(world, "sq1", "mono", features_hook=projector_fixed(400, 256))
    assert first_ok(results) < 15
    assert slam.stats.n_tracked > 0.9 * len(results)


def test_monocular_initialisation_gives_up_a_reference_no_motion_fits(world):
    """Frame 0 holds the right descriptors at scrambled positions (up to 60 px off): later frames match it plenty
    but no motion fits; kept as the reference, it would stop initialisation for as long as they see those points."""
    rng = np.random.default_rng(5)

    def scrambled_first(i, f):
        if i:
            return f
        moved = np.clip(f.keypoints + rng.uniform(-60, 60, f.keypoints.shape), 0, [CAM.width - 1, CAM.height - 1])
        return Features(moved.astype(np.float32), f.scores, f.descriptors, f.binary, f.image_size)

    slam, gt, results = run(world, "sq1", "mono", features_hook=scrambled_first)
    assert first_ok(results) < 8
    assert ate(gt, slam.trajectory(), "sim3").stats.rmse < 0.01 * path_length(gt)


@pytest.mark.slow
def test_loops_are_not_found_in_the_projector_pattern(world, vocabulary):
    """Image-fixed keypoints match at the same pixel in every keyframe, so place recognition proposes loops
    everywhere and, left in verification, they place the query at the candidate's pose. Every verified loop must
    instead agree with the true relative pose."""
    slam, gt, _ = run(world, "sq2", "rgbd", vocabulary, features_hook=projector_fixed(400, 256))
    loops = slam.loop_closures
    assert loops
    for lc in loops:
        a, b = (gt.poses[np.argmin(np.abs(gt.t - slam.map.keyframes[k].t))] for k in (lc.match_kf, lc.query_kf))
        true = np.linalg.inv(a) @ b
        assert np.linalg.norm(true[:3, 3] - lc.T_match_query[:3, 3]) < 0.1, (lc.match_kf, lc.query_kf)
