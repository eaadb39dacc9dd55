"""Lucas-Kanade point following: true motion recovered, unreliable and image-fixed tracks refused."""
import cv2
import numpy as np

from slam.optical_flow import follow, spread_subset


def textured(seed: int, size=(240, 320), blur: float = 8.0) -> np.ndarray:
    """Smooth low-contrast texture, like denoised dark IR (a few grey levels of structure)."""
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.normal(size=size).astype(np.float32), (0, 0), blur)
    return np.clip(100 + 12 * noise / noise.std(), 0, 255).astype(np.uint8)


def shifted(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(image, M, image.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def grid_points() -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(60, 261, 20), np.arange(60, 181, 20))
    return np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)


def test_follows_a_shift_larger_than_the_window_to_a_tenth_of_a_pixel():
    a = textured(0)
    b = shifted(a, 27.0, -6.5)  # a 9° turn at 5 fps moves 320×240 IR1 about 27 px
    uv = grid_points()
    moved, keep = follow(a, b, uv, window=41, levels=3, max_forward_backward_px=1.0, min_motion_px=2.0)
    assert keep.mean() > 0.8
    err = np.linalg.norm(moved[keep] - (uv[keep] + [27.0, -6.5]), axis=1)
    assert np.median(err) < 0.1


def test_refuses_tracks_whose_patch_changed_and_tracks_that_kept_their_pixel():
    a = textured(1)
    b = shifted(a, 8.0, 0.0)
    b[:, 160:] = textured(2)[:, 160:]  # the right half is another scene: nothing there can be followed back
    uv = grid_points()
    _, keep = follow(a, b, uv, window=41, levels=3, max_forward_backward_px=1.0, min_motion_px=2.0)
    left, right = uv[:, 0] < 130, uv[:, 0] > 190
    assert keep[left].mean() > 0.9 and keep[right].mean() < 0.2
    _, still = follow(a, a.copy(), uv, window=41, levels=3, max_forward_backward_px=1.0, min_motion_px=2.0)
    assert not still.any()  # the projector's residue rides with the camera: a track that did not move is dropped


def test_a_capped_subset_covers_every_occupied_cell_before_any_cell_gives_a_second_point():
    rng = np.random.default_rng(0)
    crowd = rng.uniform([0, 0], [40, 40], size=(200, 2))  # one corner of a 640×480 image, inside one cell
    spread = np.stack(np.meshgrid(np.arange(100, 600, 100), np.arange(100, 480, 100)), -1).reshape(-1, 2) + 5.0
    uv = np.concatenate([crowd, spread])
    priority = np.zeros(len(uv))
    priority[17] = 5  # the crowd's best point (most observations)
    keep = spread_subset(uv, priority, 30, (640, 480), grid=(16, 12))
    assert len(keep) == 30 and np.all(np.diff(keep) > 0)
    assert set(range(200, len(uv))) <= set(keep)  # all 20 lone points, and the crowd's 10 best
    assert 17 in keep and np.sum(keep < 200) == 10
    assert np.array_equal(spread_subset(uv, priority, len(uv), (640, 480)), np.arange(len(uv)))
