"""The pose pairs `slam eval-features` scores on: per test scene, pairs along its FB and SQ1 paths a fixed baseline
apart, each with a random homography, and every preprocessing's images of a pair.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from denoise.base import Denoiser
from denoise.eval_set import scene_paths
from frontend.homography import sample_homography

PAIR_BASELINE_M = 0.15  # camera travel between the two frames of a sequence pair (≈ 30 px disparity at 2 m)


@dataclass(frozen=True)
class PosePair:
    """Two poses of one path (frame seeds for the renderer) and the homography that warps frame A."""

    seed_a: int
    T_world_a: np.ndarray
    seed_b: int
    T_world_b: np.ndarray
    homography: np.ndarray


def pose_pairs(scene, seed: int, n: int, width: int, height: int) -> list[PosePair]:
    """n pairs along the scene's FB and SQ1 paths, drawn from a seed of the scene's own (the same at every lighting):
    a random pose, and the first later one (earlier, at the end of a path) PAIR_BASELINE_M away from it."""
    rng, paths = scene_paths(scene, seed)
    pairs = []
    for k in range(n):
        traj = paths[k % len(paths)]
        i = int(rng.integers(len(traj)))
        far = np.linalg.norm(traj.positions - traj.positions[i], axis=1) >= PAIR_BASELINE_M
        later, earlier = np.flatnonzero(far[i:]), np.flatnonzero(far[:i])
        j = i + int(later[0]) if len(later) else int(earlier[-1])
        pairs.append(PosePair(10_000 * k + i, traj.poses[i], 10_000 * k + j, traj.poses[j],
                              sample_homography(rng, height, width)))
    return pairs


def warp(image: np.ndarray, homography: np.ndarray) -> np.ndarray:
    """The image seen through the homography (frontend.homography convention), zero outside the source."""
    h, w = image.shape
    return cv2.warpPerspective(image, homography, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=0)


def prepared_images(ir_a: np.ndarray, ir_b: np.ndarray, clean_a: np.ndarray, clean_b: np.ndarray,
                    homography: np.ndarray, methods: dict[str, Denoiser | None]) -> dict[str, list[np.ndarray]]:
    """Per preprocessing: [A, B, A warped]; denoisers run on the warped sensor frame, `clean` (None) is warped."""
    out = {}
    for name, method in methods.items():
        if method is None:
            out[name] = [clean_a, clean_b, warp(clean_a, homography)]
        else:
            out[name] = [method(ir_a), method(ir_b), method(warp(ir_a, homography))]
    return out
