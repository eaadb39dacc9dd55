"""bench.frame_match_truth: matches are scored against depth and the true poses; a pattern that keeps its pixel is
counted as image-fixed, not as correct; the correct matches' error measures how well the keypoints are placed, and
the motion kept whether they lag the scene."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from bench.frame_match_truth import frame_images, pair_counts
from datasets.errors import InputError
from datasets.camera import D455_IR_640
from datasets.trajectory import Trajectory
from frontend.registry import make_extractor


def test_a_sideways_step_over_a_wall_is_correct_and_a_painted_pattern_is_image_fixed():
    cam, z, shift = D455_IR_640, 2.0, 20  # a wall 2 m away; the camera steps right so the wall moves 20 px left
    rng = np.random.default_rng(0)
    wall = cv2.GaussianBlur(rng.uniform(0, 255, (cam.height, cam.width + shift)).astype(np.float32), (0, 0), 2.5)
    wall = cv2.normalize(wall, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    images = [wall[:, :cam.width].copy(), wall[:, shift:].copy()]
    spots = [(x, y, cv2.GaussianBlur(rng.uniform(0, 255, (40, 40)).astype(np.float32), (0, 0), 1.5))
             for x, y in zip(rng.integers(40, cam.width - 80, 12), rng.integers(40, cam.height - 80, 12))]
    for image in images:  # a pattern painted at the same pixels in both frames, like the projector's
        for x, y, spot in spots:
            image[y:y + 40, x:x + 40] = cv2.normalize(spot, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    depth = np.full((cam.height, cam.width), z)
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[1, 0, 3] = shift * z / cam.fx
    gt = Trajectory(np.array([0.0, 0.1]), poses)
    frames = [(0.0, images[0], depth), (0.1, images[1], depth)]
    (n_kp, n_matches, correct, within_1px, error, kept, fixed), = pair_counts(frames, cam, gt, 1, make_extractor("orb"))
    assert n_matches > 50 and correct > 0.5 * n_matches and fixed > 10
    assert correct + fixed <= n_matches
    assert within_1px > 0.6 * correct and error < 1.0  # sharp texture: the keypoints land where the truth puts them
    assert np.isnan(kept)  # a 20 px step is no small motion
    # truth that puts the wall 2 px off: the same matches stay correct (3 px) but no longer land within 1 px
    off = poses.copy()
    off[1, 0, 3] = (shift + 2) * z / cam.fx
    (_, _, off_correct, off_within_1px, off_error, _, _), = pair_counts(frames, cam, Trajectory(gt.t, off), 1,
                                                                        make_extractor("orb"))
    assert off_correct > 0.7 * correct and off_within_1px < 0.2 * off_correct and 1.5 < off_error < 2.5
    # with the poses swapped for a standstill the wall's matches are no longer correct
    (_, _, still_correct, _, _, _, _), = pair_counts(frames, cam, Trajectory(gt.t, np.stack([np.eye(4)] * 2)), 1,
                                                     make_extractor("orb"))
    assert still_correct <= fixed + 5 and still_correct < 0.3 * correct


def test_the_flow_follows_the_wall_and_drops_the_pattern_that_kept_its_pixel():
    cam, z, shift = D455_IR_640, 2.0, 20
    rng = np.random.default_rng(1)
    wall = cv2.GaussianBlur(rng.uniform(0, 255, (cam.height, cam.width + shift)).astype(np.float32), (0, 0), 4.0)
    wall = cv2.normalize(wall, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    images = [wall[:, :cam.width].copy(), wall[:, shift:].copy()]
    depth = np.full((cam.height, cam.width), z)
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[1, 0, 3] = shift * z / cam.fx
    frames = [(0.0, images[0], depth), (0.1, images[1], depth)]
    row, = pair_counts(frames, cam, Trajectory(np.array([0.0, 0.1]), poses), 1, make_extractor("orb"), flow_window=21)
    followed, correct = row[7], row[8]
    assert followed > 100 and correct > 0.9 * followed
    still = [(0.0, images[0], depth), (0.1, images[0].copy(), depth)]
    row, = pair_counts(still, cam, Trajectory(np.array([0.0, 0.1]), np.stack([np.eye(4)] * 2)), 1,
                       make_extractor("orb"), flow_window=21)
    assert row[7] == 0  # nothing moved: every track kept its pixel and is dropped


def test_motion_kept_is_one_when_the_keypoints_move_with_the_scene_and_less_when_they_lag_it():
    cam, z, shift = D455_IR_640, 2.0, 5  # a small step, like a straight's at 5 fps
    rng = np.random.default_rng(2)
    wall = cv2.GaussianBlur(rng.uniform(0, 255, (cam.height, cam.width + shift)).astype(np.float32), (0, 0), 2.5)
    wall = cv2.normalize(wall, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    depth = np.full((cam.height, cam.width), z)
    frames = [(0.0, wall[:, :cam.width].copy(), depth), (0.1, wall[:, shift:].copy(), depth)]

    def kept(true_shift_px: float) -> float:
        poses = np.stack([np.eye(4), np.eye(4)])
        poses[1, 0, 3] = true_shift_px * z / cam.fx
        row, = pair_counts(frames, cam, Trajectory(np.array([0.0, 0.1]), poses), 1, make_extractor("orb"))
        return row[5]

    assert abs(kept(shift) - 1.0) < 0.03
    assert abs(kept(shift + 1) - shift / (shift + 1)) < 0.05  # the truth says 6 px where the keypoints moved 5


def test_weights_go_to_the_learned_frontends_only(tmp_path):
    seq = Path(__file__).resolve().parents[1] / "data" / "sample" / "test-office_sq1_ell"
    missing = tmp_path / "candidate.pt"
    frames, cam, _ = frame_images(seq, "ir-classical", 0.25, missing)  # a classical row beside a candidate's
    assert len(frames) > 10 and frames[0][1].shape == (cam.height // 4, cam.width // 4)
    with pytest.raises(InputError, match="candidate.pt"):
        frame_images(seq, "clear-ir", 0.25, missing)
