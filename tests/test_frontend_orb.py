"""ORB baseline: contract of the Features it returns, and ORB + Hamming matching on a shifted image."""
import cv2
import numpy as np
import pytest

from datasets.errors import InputError
from frontend import make_extractor
from frontend.matching import match_features


def textured(seed=0, h=240, w=320):
    rng = np.random.default_rng(seed)
    img = cv2.resize((rng.random((h // 8, w // 8)) * 255).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    for _ in range(25):
        x, y = rng.integers(0, w), rng.integers(0, h)
        cv2.rectangle(img, (int(x), int(y)), (int(x + rng.integers(5, 40)), int(y + rng.integers(5, 40))),
                      int(rng.integers(0, 256)), -1)
    return cv2.GaussianBlur(img, (3, 3), 0)


def test_orb_features_contract():
    extractor = make_extractor("orb", top_k=300, border=20)
    f = extractor.extract(textured())
    assert f.binary and f.descriptors.dtype == np.uint8 and f.descriptors.shape == (len(f), 32)
    assert 100 < len(f) <= 300 and np.all(np.diff(f.scores) <= 0)
    assert f.keypoints[:, 0].min() >= 20 and f.keypoints[:, 0].max() <= 320 - 21
    assert f.keypoints[:, 1].min() >= 20 and f.keypoints[:, 1].max() <= 240 - 21


def test_orb_radius_suppression_spreads_keypoints():
    img = textured(1)
    dense = make_extractor("orb", top_k=0, nms_radius=0).extract(img)
    sparse = make_extractor("orb", top_k=0, nms_radius=6).extract(img)
    assert len(sparse) < len(dense)
    d = np.linalg.norm(sparse.keypoints[:, None] - sparse.keypoints[None], axis=2)
    s = sparse.scores
    close = (d > 0) & (d < 5)  # pairs inside the window (rounded to pixels): none may be strictly weaker
    assert not np.any(close & (s[:, None] < s[None, :]))


def test_orb_hamming_matches_a_shifted_image():
    img = textured(2)
    shift = np.array([13.0, 7.0])
    moved = cv2.warpAffine(img, np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]), (320, 240))
    extractor = make_extractor("orb", top_k=500)
    f0, f1 = extractor.extract(img), extractor.extract(moved)
    m = match_features(f0, f1, ratio=0.8, max_distance=64)
    assert len(m) > 80
    error = np.linalg.norm(f1.keypoints[m.index1] - f0.keypoints[m.index0] - shift, axis=1)
    assert np.median(error) < 0.5
    assert np.mean(error < 3.0) > 0.9  # coarse pyramid levels quantise positions to a few pixels


def test_orb_rejects_weights_and_bad_options():
    with pytest.raises(InputError, match="orb"):
        make_extractor("orb", weights="x.pth")
    with pytest.raises(InputError, match="top_k"):
        make_extractor("orb", top_k=-1)


def test_orb_on_a_blank_image_returns_empty_features_of_the_right_kind():
    f = make_extractor("orb").extract(np.full((64, 80), 100, np.uint8))
    assert len(f) == 0 and f.descriptors.shape == (0, 32) and f.descriptors.dtype == np.uint8
    assert f.image_size == (80, 64)


def test_orb_finds_corners_in_a_dark_low_contrast_frame():
    """A dark room's denoised IR frame: contrast below FAST's usual threshold of 20 grey levels still gives corners."""
    dark = (textured(3).astype(np.float32) * 0.12 + 10).astype(np.uint8)
    assert np.ptp(dark) < 40
    assert len(make_extractor("orb", top_k=500).extract(dark)) > 100


def test_orb_on_a_washed_out_frame_finds_the_corners_of_the_full_contrast_frame():
    """Denoised IR from a dark room keeps its structure in a few grey levels (std ~7): the low-threshold pass
    stretches the frame first, so it finds the same corners as on the full-contrast frame, not a handful."""
    full = textured(4)
    washed = (full.astype(np.float32) * 0.06 + 110).round().astype(np.uint8)  # ~15 grey levels of contrast
    orb = make_extractor("orb", top_k=500)
    a, b = orb.extract(full), orb.extract(washed)
    assert len(b) > 0.6 * len(a) > 100
    d = np.linalg.norm(b.keypoints[:, None] - a.keypoints[None], axis=2).min(axis=1)
    assert np.mean(d < 2.0) > 0.6  # at the same places


def test_orb_second_pass_is_decided_on_the_keypoints_that_survive_suppression():
    """A washed-out frame with one small patch of pixel noise: the patch alone gives the first pass more than top_k/2
    FAST corners, but radius suppression leaves a few dozen. Counting survivors sends the frame to the stretched
    low-threshold pass, which finds the frame's own structure, not just the patch."""
    rng = np.random.default_rng(5)
    image = (textured(5).astype(np.float32) * 0.06 + 110).round().astype(np.uint8)  # ~15 grey levels of contrast
    x0, y0, side = 140, 100, 32
    noise = (rng.random((side // 2, side // 2)) < 0.5).astype(np.uint8) * 255
    image[y0:y0 + side, x0:x0 + side] = np.kron(noise, np.ones((2, 2), np.uint8))
    top_k = 300
    raw_first_pass = cv2.ORB_create(nfeatures=4 * top_k, fastThreshold=20, scoreType=cv2.ORB_HARRIS_SCORE).detect(image)
    assert len(raw_first_pass) >= top_k // 2  # the old rule (raw count) would have kept the first pass

    f = make_extractor("orb", top_k=top_k).extract(image)
    in_patch = np.all((f.keypoints >= [x0 - 4, y0 - 4]) & (f.keypoints <= [x0 + side + 4, y0 + side + 4]), axis=1)
    assert len(f) > top_k // 2
    assert np.sum(~in_patch) > 0.7 * len(f)
