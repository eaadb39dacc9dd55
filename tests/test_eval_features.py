"""Feature benchmark: the metrics on cases with a known answer (homography and depth/pose transfer, repeatability,
matching score, homography and relative-pose error, phantom rate) and `slam eval-features` end to end on one pair."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from datasets.camera import Camera
from datasets.sim.rig import rotation_rpy, transform
from frontend import eval_pairs
from frontend.eval_report import SHEET_TILE_WIDTH
from frontend.evaluation import (PairScores, corner_error, correct_matches, depth_transfers, dilate_mask,
                                 direction_angle_deg, estimate_homography, homography_transfers, on_dots,
                                 relative_pose, relative_pose_error, repeated, rotation_angle_deg, score_pair)
from frontend.features import Features
from frontend.homography import sample_homography, warp_points
from frontend.matching import Matches

SIZE = (160, 120)
CAMERA = Camera(160, 120, 100.0, 100.0, 79.5, 59.5)


def _points(n: int, seed: int = 0, margin: float = 20.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([margin, margin], [SIZE[0] - 1 - margin, SIZE[1] - 1 - margin], (n, 2)).astype(np.float32)


def _features(keypoints: np.ndarray, descriptors: np.ndarray) -> Features:
    return Features(keypoints.astype(np.float32), np.ones(len(keypoints), np.float32), descriptors, False, SIZE)


def _identity_matches(n: int) -> Matches:
    return Matches(np.arange(n), np.arange(n), np.zeros(n, np.float32))


# ------------------------------------------------------------------------------------------ homography pairs
def test_identity_homography_repeats_every_keypoint_and_a_shift_beyond_threshold_none():
    kp = np.stack(np.meshgrid(np.arange(20, 140, 10), np.arange(20, 100, 10)), -1).reshape(-1, 2).astype(np.float32)
    a_to_b, b_to_a = homography_transfers(np.eye(3), SIZE, SIZE)
    seen_a, hit_a, seen_b, hit_b = repeated(kp, kp, a_to_b, b_to_a)
    assert seen_a.all() and hit_a.all() and seen_b.all() and hit_b.all()
    shifted = kp + np.float32([2.0, 0.0])
    assert repeated(kp, shifted, a_to_b, b_to_a)[1].all()  # 2 px: within the 3 px threshold
    assert not repeated(kp, kp + np.float32([4.0, 0.0]), a_to_b, b_to_a)[1].any()  # grid spacing 10 px


def test_keypoints_warped_by_the_true_homography_score_one_and_by_its_inverse_near_zero():
    H = sample_homography(np.random.default_rng(3), SIZE[1], SIZE[0])
    kp_a = _points(80, seed=1)
    kp_b = warp_points(H, kp_a)
    desc = np.eye(80, dtype=np.float32)
    fa, fb = _features(kp_a, desc), _features(kp_b, desc)
    truth = score_pair(fa, fb, _identity_matches(80), *homography_transfers(H, SIZE, SIZE))
    assert truth.repeatability == 1.0 and truth.matching_score == 1.0 and truth.match_precision == 1.0
    # only keypoints landing inside the other image count as shared
    landed = warp_points(H, kp_a)
    inside = (landed[:, 0] >= 4) & (landed[:, 1] >= 4) & (landed[:, 0] <= SIZE[0] - 5) & (landed[:, 1] <= SIZE[1] - 5)
    assert truth.shared_a == inside.sum()
    wrong = score_pair(fa, fb, _identity_matches(80), *homography_transfers(np.linalg.inv(H), SIZE, SIZE))
    assert wrong.match_precision < 0.1 and wrong.repeatability < 0.3


def test_matching_score_counts_correct_matches_over_shared_keypoints():
    kp = _points(40)
    desc = np.eye(40, dtype=np.float32)
    a_to_b, b_to_a = homography_transfers(np.eye(3), SIZE, SIZE)
    half = Matches(np.arange(20), np.r_[np.arange(10), np.arange(10) + 20], np.zeros(20, np.float32))
    s = score_pair(_features(kp, desc), _features(kp, desc), half, a_to_b, b_to_a)
    assert s.correct == 10 and s.matches == 20
    assert s.matching_score == pytest.approx(10 / 40) and s.match_precision == pytest.approx(0.5)


def test_corner_error_of_the_truth_is_zero_of_a_shift_its_length_and_of_no_estimate_inf():
    H = sample_homography(np.random.default_rng(0), SIZE[1], SIZE[0])
    assert corner_error(H, H, SIZE) == pytest.approx(0.0, abs=1e-9)
    shift = np.array([[1.0, 0, 3.0], [0, 1.0, 4.0], [0, 0, 1.0]])
    assert corner_error(shift @ H, H, SIZE) == pytest.approx(5.0, abs=1e-4)
    assert corner_error(None, H, SIZE) == float("inf")


def test_ransac_recovers_the_homography_despite_outlier_matches():
    H = sample_homography(np.random.default_rng(5), SIZE[1], SIZE[0])
    kp_a = _points(100, seed=2)
    kp_b = warp_points(H, kp_a)
    kp_b[:30] = _points(30, seed=9)  # 30 % outliers
    estimate = estimate_homography(kp_a, kp_b, _identity_matches(100))
    assert corner_error(estimate, H, SIZE) < 0.5
    assert estimate_homography(kp_a, kp_b, _identity_matches(3)) is None


# -------------------------------------------------------------------------------------------- sequence pairs
def _plane_views(distance: float = 2.0, shift_x: float = 0.1):
    """Two fronto-parallel views of a wall at `distance`: B is A moved `shift_x` metres to the right."""
    depth = np.full((SIZE[1], SIZE[0]), distance, np.float32)
    T_world_a, T_world_b = np.eye(4), transform(np.eye(3), [shift_x, 0.0, 0.0])
    return depth, T_world_a, T_world_b


def test_depth_transfer_moves_points_by_the_stereo_disparity_and_back():
    depth, T_a, T_b = _plane_views()
    a_to_b, b_to_a = depth_transfers(CAMERA, depth, depth, T_a, T_b)
    kp = _points(30)
    landed, seen = a_to_b(kp)
    # a camera moved right sees the wall move left by f·b/z pixels
    np.testing.assert_allclose(landed, kp - np.float32([100.0 * 0.1 / 2.0, 0.0]), atol=1e-4)
    back, seen_back = b_to_a(landed[seen])
    np.testing.assert_allclose(back, kp[seen], atol=1e-4)
    assert seen.all() and seen_back.all()


def test_depth_transfer_rejects_occluded_points_and_points_without_depth():
    depth, T_a, T_b = _plane_views()
    depth_b = depth.copy()
    depth_b[:, :80] = 1.0  # something in front of the wall in B's left half
    depth_a = depth.copy()
    depth_a[:60] = 0.0  # no depth in A's top half
    a_to_b, _ = depth_transfers(CAMERA, depth_a, depth_b, T_a, T_b)
    kp = np.float32([[100, 100], [40, 100], [100, 20]])  # lands right of 80 / left of 80 / no depth
    _, seen = a_to_b(kp)
    assert seen.tolist() == [True, False, False]


def test_correct_matches_follow_the_true_relative_pose():
    depth, T_a, T_b = _plane_views()
    a_to_b, _ = depth_transfers(CAMERA, depth, depth, T_a, T_b)
    kp_a = _points(20)
    kp_b = a_to_b(kp_a)[0] + np.float32([1.0, -1.0])
    kp_b[:5] += 10.0  # five wrong
    assert correct_matches(kp_a, kp_b, _identity_matches(20), a_to_b).tolist() == [False] * 5 + [True] * 15


def test_relative_pose_from_true_correspondences_and_its_failure_on_shuffled_ones():
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-1.5, 1.5, 200), rng.uniform(-1, 1, 200), rng.uniform(2, 5, 200)])
    T_world_a = np.eye(4)
    T_world_b = transform(rotation_rpy(0.02, -0.1, 0.05), [0.15, 0.02, 0.05])
    T_b_a = relative_pose(T_world_a, T_world_b)
    p_b = points @ T_b_a[:3, :3].T + T_b_a[:3, 3]
    big = Camera(640, 480, 387.0, 387.0, 323.0, 237.0)
    kp_a, kp_b = big.project(points).astype(np.float32), big.project(p_b).astype(np.float32)
    rot, trans = relative_pose_error(kp_a, kp_b, _identity_matches(200), big.K, T_b_a)
    assert rot < 0.1 and trans < 0.5
    shuffled = Matches(np.arange(200), rng.permutation(200), np.zeros(200, np.float32))
    rot, trans = relative_pose_error(kp_a, kp_b, shuffled, big.K, T_b_a)
    assert max(rot, trans) > 5.0
    assert relative_pose_error(kp_a, kp_b, _identity_matches(4), big.K, T_b_a) == (float("inf"), float("inf"))
    # no motion at all (raw-IR keypoints locked on the projector's dots): no pose, and no OpenCV exception
    assert relative_pose_error(kp_a, kp_a, _identity_matches(200), big.K, T_b_a) == (float("inf"), float("inf"))


def test_angles_between_rotations_and_sign_free_directions():
    R = rotation_rpy(0.0, 0.0, np.radians(30))
    assert rotation_angle_deg(np.eye(3), R) == pytest.approx(30.0)
    assert direction_angle_deg(np.array([1.0, 0, 0]), np.array([-2.0, 0, 0])) == pytest.approx(0.0)
    assert direction_angle_deg(np.array([1.0, 0, 0]), np.array([0, 0, 3.0])) == pytest.approx(90.0)


# ---------------------------------------------------------------------------------------- phantom features
def test_phantom_features_on_off_and_near_the_dot_mask():
    mask = np.zeros((SIZE[1], SIZE[0]), bool)
    mask[50:55, 60:65] = True
    assert on_dots(np.float32([[60, 50], [64.4, 54.4], [62, 52]]), mask).mean() == 1.0  # every keypoint on the dot
    assert not on_dots(np.float32([[10, 10], [100, 100]]), mask).any()
    near = np.float32([[65, 52], [62, 20]])  # one pixel right of the dot, far from it
    assert on_dots(near, mask, dilation_px=1).tolist() == [True, False]
    assert on_dots(near, mask, dilation_px=0).tolist() == [False, False]
    assert dilate_mask(mask, 1).sum() == 5 * 5 + 4 * 5  # a 3×3 disc (cross) grows each side by one row/column


def test_pair_counts_pool_so_a_pair_with_few_keypoints_weighs_little():
    big = PairScores(shared_a=100, shared_b=100, repeated=100, matches=50, correct=40)
    tiny = PairScores(shared_a=1, shared_b=1, repeated=2, matches=1, correct=1)
    pooled = big + tiny
    assert tiny.repeatability == 1.0 and pooled.repeatability == pytest.approx(102 / 202)
    assert pooled.matching_score == pytest.approx(2 * 41 / 202) and pooled.match_precision == pytest.approx(41 / 51)
    assert np.isnan(PairScores.zero().repeatability) and PairScores.zero() + tiny == tiny


# --------------------------------------------------------------------------------------------- the command
def test_pose_pairs_are_a_baseline_apart_reproducible_and_scene_specific():
    from datasets.sim import make_scene

    office, lab = make_scene("test-office"), make_scene("test-lab")
    pairs = eval_pairs.pose_pairs(office, 0, 4, 640, 480)
    for p in pairs:
        travel = np.linalg.norm(p.T_world_b[:3, 3] - p.T_world_a[:3, 3])
        assert eval_pairs.PAIR_BASELINE_M <= travel < eval_pairs.PAIR_BASELINE_M + 0.05
    again = eval_pairs.pose_pairs(office, 0, 4, 640, 480)
    assert all(np.array_equal(p.T_world_a, q.T_world_a) and np.array_equal(p.homography, q.homography)
               for p, q in zip(pairs, again))
    other = eval_pairs.pose_pairs(lab, 0, 4, 640, 480)
    assert not np.allclose(pairs[0].T_world_a, other[0].T_world_a)


def test_eval_features_end_to_end_on_one_pair(tmp_path, monkeypatch, capsys):
    from slam import cli

    torch.set_num_threads(1)
    monkeypatch.setitem(cli.COMMANDS, "eval-features", ("frontend.eval_command", "benchmark extractors"))
    monkeypatch.setattr("denoise.eval_command.default_weights_path", lambda name: tmp_path / "none" / f"{name}.pt")
    monkeypatch.setattr("frontend.superpoint.SHIPPED_WEIGHTS", tmp_path / "none" / "superpoint_joint.pth")
    out = tmp_path / "eval"
    rc = cli.main(["eval-features", "--out", str(out), "--scenes", "test-lab", "--lights", "ll", "--frames", "1",
                   "--extractors", "orb", "superpoint", "--preprocess", "raw-ir", "clean", "unet",
                   "--threads", "1", "--rounds", "1"])
    assert rc == 0
    err = capsys.readouterr().err
    assert "skipped extractor superpoint: " in err and "superpoint_joint.pth: SuperPoint weights file not found" in err
    assert "skipped preprocessing unet: no weights file" in err
    result = json.loads((out / "results.json").read_text())
    assert set(result["skipped"]["extractors"]) == {"superpoint"} and set(result["skipped"]["preprocess"]) == {"unet"}
    orb = result["results"]["orb"]
    assert set(orb) == {"raw-ir", "clean"} and all(set(v) == {"ll"} for v in orb.values())
    raw, clean = orb["raw-ir"]["ll"], orb["clean"]["ll"]
    assert raw["pairs"] == clean["pairs"] == 1
    # the paper's argument: corners on raw IR sit on the projector's dots, far above the dots' share of the image
    assert raw["phantom_rate"] > raw["dot_coverage"] + 0.25
    assert raw["phantom_rate"] > clean["phantom_rate"]
    # the clean target is the easy case: its matches are mostly right and give the pose
    assert clean["sequence"]["match_precision"] > 0.5
    assert clean["sequence"]["rotation_error_median_deg"] < 5.0
    assert 0 < clean["homography"]["repeatability"] <= 1
    assert set(result["latency"]["orb"]) == {"640x480", "320x240"}
    assert result["per_scene"]["orb"]["raw-ir"]["test-lab ll"]["phantom_rate"] == raw["phantom_rate"]
    report = (out / "report.md").read_text()
    assert "| orb | raw-ir |" in report and "superpoint_joint.pth: SuperPoint weights file not found" in report
    sheet = cv2.imread(str(out / "keypoints.jpg"))
    assert sheet is not None and sheet.shape[1] == 2 * SHEET_TILE_WIDTH


@pytest.mark.parametrize("argv, message", [
    (["--frames", "0"], "--frames must be >= 1"),
    (["--feature-weights", "superpoint"], "expected NAME=FILE"),
    (["--feature-weights", "orb=random"], "only superpoint has a random-weights mode"),
    (["--feature-weights", "superpoint=/nonexistent/sp.pt"], "no such file /nonexistent/sp.pt"),
    (["--extractors", "orb", "--feature-weights", "superpoint=random"], "superpoint is not among --extractors"),
])
def test_eval_features_bad_flags_exit_2_with_one_line(tmp_path, monkeypatch, capsys, argv, message):
    from slam import cli

    monkeypatch.setitem(cli.COMMANDS, "eval-features", ("frontend.eval_command", "benchmark extractors"))
    assert cli.main(["eval-features", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
