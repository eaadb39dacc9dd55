"""Synthetic shapes (labels sit on real corners) and homographies (points and images warp the same way)."""
import cv2
import numpy as np
import torch

from frontend.homography import HomographyConfig, inside, sample_homography, valid_mask, warp_images, warp_points
from frontend.metrics import detection_precision_recall
from frontend.synthetic_shapes import SHAPES, corner_labels, render_synthetic


def test_every_shape_renders_and_labels_in_image_corners():
    rng = np.random.default_rng(0)
    for shape in SHAPES:
        s = render_synthetic(rng, 96, 128, shape)
        assert s.image.shape == (96, 128) and s.image.dtype == np.uint8 and s.shape == shape
        assert np.all(inside(s.corners, 96, 128))
        if shape in ("ellipses", "noise"):
            assert len(s.corners) == 0
        else:
            assert len(s.corners) >= 2
    a = render_synthetic(np.random.default_rng(5), 64, 64)
    b = render_synthetic(np.random.default_rng(5), 64, 64)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.corners, b.corners)


def test_labelled_corners_are_where_a_classical_corner_detector_fires():
    """Independent check of the labels: Shi–Tomasi corners on the rendered image land on the labelled corners."""
    rng = np.random.default_rng(1)
    precision, recall = [], []
    for i in range(24):
        s = render_synthetic(rng, 120, 160, ("polygon", "checkerboard", "cube")[i % 3], noise=2.0)
        found = cv2.goodFeaturesToTrack(s.image, 60, 0.1, 4).reshape(-1, 2)
        p, r = detection_precision_recall(found, s.corners, 3.0)
        precision.append(p)
        recall.append(r)
    assert np.mean(recall) > 0.8 and np.mean(precision) > 0.7


def test_corner_labels_encode_the_pixel_inside_its_cell():
    corners = np.array([[3.2, 1.0], [13.0, 10.6], [13.4, 9.9], [63.0, 63.0]])
    labels = corner_labels(corners, 64, 64)
    assert labels.shape == (8, 8)
    assert labels[0, 0] == 1 * 8 + 3  # row 1, col 3
    assert labels[1, 1] == 3 * 8 + 5  # first of the two corners in this cell: (13, 11) → row 3, col 5
    assert labels[7, 7] == 63
    assert np.sum(labels != 64) == 3
    choices = {int(corner_labels(corners, 64, 64, rng=np.random.default_rng(k))[1, 1]) for k in range(20)}
    assert choices == {3 * 8 + 5, 2 * 8 + 5}


def test_points_and_images_warp_consistently():
    rng = np.random.default_rng(2)
    h, w = 60, 80
    hom = sample_homography(rng, h, w, HomographyConfig(max_rotation=0.3))
    src = np.array([[30.0, 25.0]])
    dst = warp_points(hom, src)[0]
    image = np.zeros((1, 1, h, w), np.float32)
    image[0, 0, 25, 30] = 1.0
    blurred = torch.from_numpy(cv2.GaussianBlur(image[0, 0], (0, 0), 2.0))[None, None]
    warped = warp_images(blurred, hom)[0, 0].numpy()
    peak = np.unravel_index(np.argmax(warped), warped.shape)
    assert np.hypot(peak[1] - dst[0], peak[0] - dst[1]) < 1.0
    np.testing.assert_allclose(warp_points(np.linalg.inv(hom), warp_points(hom, src)), src, atol=1e-3)


def test_random_homographies_vary_and_keep_the_centre_in_view():
    rng = np.random.default_rng(3)
    homs = [sample_homography(rng, 120, 160) for _ in range(50)]
    centres = np.array([warp_points(hm, [[79.5, 59.5]])[0] for hm in homs])
    assert np.all(inside(centres, 120, 160))
    assert np.std(centres, axis=0).min() > 3
    mask = valid_mask(np.stack(homs[:4]), 4, 120, 160)
    assert mask.shape == (4, 1, 120, 160) and 0.3 < float(mask.mean()) < 1.0
