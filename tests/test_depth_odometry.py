"""Depth odometry (point-to-plane ICP) on depth images ray-cast in a box room: recovery, free directions, pyramid."""
import numpy as np
import pytest

from datasets.camera import D455_IR_640
from slam import depth_odometry
from slam.depth_odometry import DepthOdometryOptions, _halve, align, depth_pyramid
from slam.geometry import invert, rotation_angle, se3_exp, se3_log
from slam.synthetic import SensorModel, depth_image, make_room

ROOM = make_room(n_landmarks=10, seed=0)  # a 6 × 6 × 2.6 m box: four walls, floor and ceiling
CAM = D455_IR_640.scaled(0.5)  # the size `slam run` gives CLEAR-IR: 320×240


def look_at(position, target) -> np.ndarray:
    """T_world_cam of a camera at `position` looking at `target` (world z up; camera y down)."""
    forward = np.asarray(target, float) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([right, np.cross(forward, right), forward])
    T[:3, 3] = position
    return T


def pyramid_at(T_world_cam, seed=0, camera=CAM):
    depth = depth_image(ROOM, camera, T_world_cam, SensorModel(), np.random.default_rng(seed))
    return depth_pyramid(depth.astype(np.float32) * 0.001, camera.K)


def errors(T_est, T_true):
    E = invert(T_true) @ T_est
    return np.linalg.norm(E[:3, 3]), np.degrees(rotation_angle(E[:3, :3]))


def test_recovers_a_step_and_a_missed_turn_where_three_planes_are_seen():
    """Looking into a corner (two walls and the floor): every direction is constrained."""
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    for step in (se3_exp(np.array([0.0, 0.0, 0.0, 0.03, 0.0, 0.08])),  # 8 cm forward, 3 cm right
                 se3_exp(np.array([0.0, np.radians(6.0), 0.0, 0.0, 0.0, 0.08]))):  # a 6° turn the guess misses
        T_b = T_a @ step
        result = align(pyramid_at(T_a, 1), pyramid_at(T_b, 2), np.eye(4))
        t_err, r_err = errors(result.T_ref_cur, step)
        assert result.ok and result.inlier_share > 0.8
        assert t_err < 0.005 and r_err < 0.1, (t_err, r_err)


def test_a_turn_that_takes_part_of_the_view_away_is_judged_on_the_part_both_frames_see():
    """A 30° turn: 44 % of the frame's points land outside the reference's view. The rest agree, so the alignment
    holds (counted over every point, its share of 0.56 was refused); past half the view gone, it is refused."""
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    options = DepthOdometryOptions(turn_search_dps=0)
    step = se3_exp(np.array([0.0, np.radians(30.0), 0.0, 0.0, 0.0, 0.05]))
    result = align(pyramid_at(T_a, 1), pyramid_at(T_a @ step, 2), step, options)
    t_err, r_err = errors(result.T_ref_cur, step)
    assert result.inlier_share < options.min_inlier_share
    assert result.ok and t_err < 0.005 and r_err < 0.1, (t_err, r_err)
    far = se3_exp(np.array([0.0, np.radians(55.0), 0.0, 0.0, 0.0, 0.05]))
    assert not align(pyramid_at(T_a, 1), pyramid_at(T_a @ far, 2), far, options).ok

def test_depth_noise_does_not_constrain_the_directions_a_lone_wall_leaves_free():
    """A wall 3 m ahead under stereo noise (σz = 0.001·z², 9 mm, independent per pixel): sliding along it and
    turning about its normal are free. Normals of the raw noisy depth read them as constrained (eigenvalues 0.03,
    0.03, 0.12 on seed 0: noise in the regressors, which also biases the fit along them); those of the
    surface-smoothed depth leave them free (0.003, 0.003, 0.010), on every seed. The depth along the
    normal stays measured, and the smoothing leaves a plane a plane and does not cross a depth edge."""
    from slam.point_to_plane import normal_equations, surface_smoothed

    K = CAM.K
    for seed in range(5):
        rng = np.random.default_rng(seed)
        z = (3.0 + 0.001 * 9.0 * rng.standard_normal((120, 160))).astype(np.float32)
        level = depth_odometry._level(z, depth_odometry._scaled_K(K, 0.5))
        src = level.sources(2)
        h, w = level.valid.shape
        H, _, n, _, _ = normal_equations(src, np.eye(4), level.K, level.flat_vertex, level.flat_normal,
                                         level.flat_valid, w, h, 0.1)
        eigval = np.linalg.eigvalsh(H / n)
        assert (eigval[:3] < DepthOdometryOptions().min_constraint).all() and eigval[-1] > 0.5, eigval
    u = np.arange(160, dtype=np.float32)[None, :]
    plane = np.broadcast_to(1.0 / (0.4 + 0.001 * u), (120, 160)).astype(np.float32)  # a slanted wall
    np.testing.assert_allclose(surface_smoothed(plane)[1:-1, 1:-1], plane[1:-1, 1:-1], rtol=1e-5)
    step = np.where(u < 80, 1.0, 2.0) * np.ones((120, 1), np.float32)
    np.testing.assert_array_equal(surface_smoothed(step), step)

def test_a_wrong_pick_of_the_yaw_search_does_not_override_a_good_guess(monkeypatch):
    """The coarsest depth alone sometimes prefers a wrong turn; ICP also runs from the guess itself, and the
    alignment whose inliers fit closer wins (here the search is made to pick a 25° wrong turn)."""
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    step = se3_exp(np.array([0.0, 0.0, 0.0, 0.02, 0.0, 0.08]))
    wrong = se3_exp(np.array([0.0, np.radians(25.0), 0.0, 0.0, 0.0, 0.0]))
    monkeypatch.setattr(depth_odometry, "_best_turn", lambda ref, src, T, options, dt_s: T @ wrong)
    result = align(pyramid_at(T_a, 1), pyramid_at(T_a @ step, 2), step)
    t_err, r_err = errors(result.T_ref_cur, step)
    assert result.ok and t_err < 0.005 and r_err < 0.1, (t_err, r_err)


def test_of_two_converged_starts_the_closer_fit_wins_not_the_larger_share(monkeypatch):
    """At a pose slid along a wall more of the frame lies within the inlier distance, less closely (test-lab SQ1,
    frame 413: share 0.967 against 0.956 at the true step, rmse 0.0181 against 0.0176 m): the lower rmse wins."""
    true_step, slid = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.01])), se3_exp(np.array([0.0, 0, 0, 0.04, 0, 0.01]))

    def refine(reference, current, T, T0, options, sigma):
        share, rmse = (0.967, 0.0181) if T[0, 3] > 0.02 else (0.956, 0.0176)
        return depth_odometry.DepthAlignment(T, 1000, share, rmse, 0.05, True, np.zeros((6, 0)))

    monkeypatch.setattr(depth_odometry, "_refine", refine)
    for guess, turned in ((true_step, slid), (slid, true_step)):  # either start may be the motion model's
        monkeypatch.setattr(depth_odometry, "_best_turn", lambda ref, src, T, options, dt_s, turned=turned: turned)
        result = align(pyramid_at(np.eye(4)), pyramid_at(np.eye(4)), guess, dt_s=1 / 30)
        assert np.allclose(result.T_ref_cur, true_step, atol=1e-9)


def test_the_yaw_search_spans_the_turn_a_frame_interval_allows(monkeypatch):
    """Yaw guesses within turn_search_dps × the frame interval, in turn_step_dps × interval steps: ±12° in 3° steps
    at 5 fps, ±2° in 0.5° steps at 30 Hz (a ±12° search at 30 Hz found wrong minima in corners)."""
    tried = []
    real = depth_odometry.truncated_cost

    def cost(src, candidate, *rest):
        tried.append(np.degrees(se3_log(candidate)[1]))
        return real(src, candidate, *rest)

    monkeypatch.setattr(depth_odometry, "truncated_cost", cost)
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    reference, current = pyramid_at(T_a, 1), pyramid_at(T_a, 2)
    for dt, span, count in ((0.2, 12.0, 9), (1 / 30, 2.0, 9)):
        tried.clear()
        align(reference, current, np.eye(4), dt_s=dt)
        assert len(tried) == count and max(tried) == pytest.approx(span) and min(tried) == pytest.approx(-span)
    tried.clear()
    align(reference, current, np.eye(4), dt_s=0.0)  # no interval known: no search
    assert not tried


def test_a_guess_off_the_rotations_comes_back_a_rotation():
    """The motion model composes poses frame after frame; ICP must hand back a rigid pose, not the guess's rounding
    (it grew about fourfold a frame through the velocity, to a 3.5° error after 20 depth-posed frames)."""
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    step = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.08]))
    guess = step.copy()
    guess[:3, :3] *= 1.002  # a scaled "rotation", as composition drifts to
    result = align(pyramid_at(T_a, 1), pyramid_at(T_a @ step, 2), guess)
    R = result.T_ref_cur[:3, :3]
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12 and np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert errors(result.T_ref_cur, step)[0] < 0.005


def test_a_direction_the_geometry_leaves_free_keeps_the_guess():
    """Facing one wall from close by, ICP cannot tell sliding along it: it keeps the guess's lateral motion there
    (here the guess says 4 cm left, the truth 0) and still corrects the distance to the wall."""
    T_a = look_at(np.array([2.2, 0.0, 1.3]), [3.0, 0.0, 1.3])  # 0.8 m from the +x wall: nothing else in view
    truth = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.05]))  # 5 cm towards the wall
    guess = se3_exp(np.array([0.0, 0.0, 0.0, -0.04, 0.0, 0.0]))  # 4 cm sideways, no forward motion
    result = align(pyramid_at(T_a, 1), pyramid_at(T_a @ truth, 2), guess)
    assert result.constraint < DepthOdometryOptions().min_constraint  # reported as under-constrained
    moved = result.T_ref_cur[:3, 3]
    assert moved[2] == pytest.approx(0.05, abs=0.004)  # along the wall's normal: measured
    assert moved[0] == pytest.approx(-0.04, abs=0.004)  # along the wall: the guess, not a slide anywhere else
    in_free = lambda twist: np.linalg.norm(result.free.T @ twist)  # share of a unit twist within the free span
    assert in_free(np.array([0.0, 0, 0, 1, 0, 0])) > 0.95  # sliding sideways is handed on as free ...
    assert in_free(np.array([0.0, 0, 0, 0, 0, 1])) < 0.05  # ... the distance to the wall is not


def test_a_frame_without_depth_is_refused_not_guessed():
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    empty = depth_pyramid(np.zeros((CAM.height, CAM.width), np.float32), CAM.K)
    result = align(pyramid_at(T_a), empty, np.eye(4))
    assert not result.ok and result.n_inliers == 0
    assert np.array_equal(result.T_ref_cur, np.eye(4))


def test_pyramid_levels_keep_the_geometry():
    """Halving keeps pixel centres (c' = (c + 0.5)/2 − 0.5): every level's vertices lie on the same planes."""
    T = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    pyramid = pyramid_at(T, camera=D455_IR_640)
    assert [lvl.valid.shape for lvl in pyramid.levels] == [(30, 40), (60, 80), (120, 160)]
    for level in pyramid.levels:
        X = level.vertex[level.valid] @ T[:3, :3].T + T[:3, 3]
        # distance of each world point to the nearest face of the box
        d = np.minimum(np.abs(X - ROOM.room_min), np.abs(X - ROOM.room_max)).min(axis=1)
        assert np.median(d) < 0.01


def test_halving_does_not_average_across_a_depth_edge():
    z = np.full((4, 4), 1.0, np.float32)
    z[:, 1:] = 3.0  # an edge inside the first 2×2 blocks
    half = _halve(z)
    assert half[0, 0] == 0 and half[0, 1] == pytest.approx(3.0)


def test_se3_log_inverts_se3_exp():
    for xi in (np.array([0.1, -0.2, 0.3, 1.0, 2.0, 3.0]), np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])):
        assert np.allclose(se3_log(se3_exp(xi)), xi, atol=1e-9)


def test_a_coarse_level_too_sparse_to_align_is_skipped_not_fatal():
    """Far, noisy depth leaves the coarsest level nearly empty (_halve drops what is not one surface): ICP starts at
    the first level with enough points instead of giving no pose."""
    T_a = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])
    step = se3_exp(np.array([0.0, 0.0, 0.0, 0.03, 0.0, 0.08]))

    def sparse(pyramid):
        coarse = pyramid.levels[0]
        keep = np.zeros_like(coarse.valid)
        keep[tuple(np.argwhere(coarse.valid)[:5].T)] = True  # five pixels: under the six ICP needs
        return depth_odometry.DepthPyramid([depth_odometry.DepthLevel(coarse.K, coarse.vertex, coarse.normal, keep),
                                            *pyramid.levels[1:]])

    ref, cur = sparse(pyramid_at(T_a, 1)), sparse(pyramid_at(T_a @ step, 2))
    assert not align(ref, cur, np.eye(4), DepthOdometryOptions(min_level_points=0)).ok
    result = align(ref, cur, np.eye(4))
    t_err, r_err = errors(result.T_ref_cur, step)
    assert result.ok and t_err < 0.005 and r_err < 0.1, (t_err, r_err)


def test_no_level_slides_along_a_wall_it_cannot_see(monkeypatch):
    """The coarse levels once stepped in every direction, leaving the finest level to undo what it found free. In a
    turn of the test-lab SQ1 the 40×30 level slid 5 cm along a wall on 252 points (eigenvalue 0.0003), to where the
    finest level saw that direction as constrained and kept the slide. At 30 Hz every level now keeps the guess along
    a wall it cannot see (the coarse ones by the prior on the guess's translation, the finest by leaving it free), and
    the distance to the wall is still measured."""
    outputs = []
    real = depth_odometry._iterate

    def spy(ref, src, T, *rest):
        step = real(ref, src, T, *rest)
        outputs.append((ref.valid.shape, step.T.copy(), step.eigval[0]))
        return step

    monkeypatch.setattr(depth_odometry, "_iterate", spy)
    T_a = look_at(np.array([2.2, 0.0, 1.3]), [3.0, 0.0, 1.3])  # 0.8 m from the +x wall: nothing else in view
    truth = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.02]))  # 2 cm towards the wall
    guess = se3_exp(np.array([0.0, 0.0, 0.0, -0.01, 0.0, 0.0]))  # 1 cm sideways, no forward motion
    align(pyramid_at(T_a, 1), pyramid_at(T_a @ truth, 2), guess, dt_s=1 / 30)
    coarse = [T for shape, T, weakest in outputs if shape != (120, 160)]
    assert len(coarse) >= 2 and all(weakest < DepthOdometryOptions().min_constraint for *_, weakest in outputs)
    for T in coarse + [outputs[-1][1]]:
        assert T[0, 3] == pytest.approx(-0.01, abs=0.001) and T[1, 3] == pytest.approx(0.0, abs=0.001)  # the guess
    assert outputs[-1][1][2, 3] == pytest.approx(0.02, abs=0.003)  # along the wall's normal: the depth


def test_at_30_hz_a_coarse_level_keeps_the_guess_along_a_wall_it_cannot_see():
    """A coarse level steps in every direction (the finest decides what is free), weighed against the prior on the
    guess's translation (σ = ½·a·dt², 1.1 mm at 30 Hz): along a wall it cannot see it keeps the guess, and it still
    measures the distance to the wall. Without the prior it holds too: the normals of the smoothed depth see the
    wall's own directions 10⁴ times less than its normal, numerically null, and no level steps along those."""
    T_a = look_at(np.array([2.2, 0.0, 1.3]), [3.0, 0.0, 1.3])  # 0.8 m from the +x wall: nothing else in view
    truth = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.02]))  # 2 cm towards the wall
    guess = se3_exp(np.array([0.0, 0.0, 0.0, -0.01, 0.0, 0.0]))  # 1 cm sideways, no forward motion
    ref, cur = pyramid_at(T_a, 1).levels[0], pyramid_at(T_a @ truth, 2).levels[0]
    sigma = 0.5 * DepthOdometryOptions().guess_accel * (1 / 30) ** 2
    held = depth_odometry._iterate(ref, cur.sources(1), guess, guess, 4, 0.2, 0.0, sigma).T[:3, 3]
    assert held[0] == pytest.approx(-0.01, abs=0.002)  # along the wall: the guess
    assert held[1] == pytest.approx(0.0, abs=0.002)
    assert held[2] == pytest.approx(0.02, abs=0.003)  # along its normal: the depth
    free = depth_odometry._iterate(ref, cur.sources(1), guess, guess, 4, 0.2, 0.0, 0.0).T[:3, 3]
    assert np.abs(free[:2] - [-0.01, 0.0]).max() < 0.002 and free[2] == pytest.approx(0.02, abs=0.003)
