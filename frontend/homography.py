"""Random homographies and warping, for homographic adaptation and descriptor training (SuperPoint, Sec. 5).

Convention: H maps a source pixel to a warped pixel (x right, y down, pixel centres at integers), so the warped
image satisfies warped(H·p) = source(p).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class HomographyConfig:
    """Perturbations composed about the image centre: corner jitter, scale, rotation, then translation.

    max_perspective and max_translation are fractions of the image size; scale is drawn log-uniformly.
    """

    max_perspective: float = 0.15
    min_scale: float = 0.8
    max_scale: float = 1.25
    max_rotation: float = np.pi / 6
    max_translation: float = 0.1


def sample_homography(rng: np.random.Generator, height: int, width: int,
                      config: HomographyConfig = HomographyConfig()) -> np.ndarray:
    """A random 3×3 float64 homography mapping the image's corners to perturbed positions."""
    size = np.array([width - 1, height - 1], np.float64)
    centre = size / 2
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64) * size
    moved = corners + rng.uniform(-1, 1, (4, 2)) * config.max_perspective * size
    scale = np.exp(rng.uniform(np.log(config.min_scale), np.log(config.max_scale)))
    angle = rng.uniform(-config.max_rotation, config.max_rotation)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = (moved - centre) @ rotation.T * scale + centre
    moved += rng.uniform(-1, 1, 2) * config.max_translation * size
    return cv2.getPerspectiveTransform(corners.astype(np.float32), moved.astype(np.float32)).astype(np.float64)


def warp_points(homography: np.ndarray, points: np.ndarray) -> np.ndarray:
    """N×2 points through a 3×3 homography."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    q = np.hstack([p, np.ones((len(p), 1))]) @ np.asarray(homography, np.float64).T
    return (q[:, :2] / q[:, 2:3]).astype(np.float32)


def inside(points: np.ndarray, height: int, width: int, margin: float = 0.0) -> np.ndarray:
    """True for N×2 points at least `margin` pixels inside an H×W image."""
    x, y = points[:, 0], points[:, 1]
    return (x >= margin) & (y >= margin) & (x <= width - 1 - margin) & (y <= height - 1 - margin)


def warp_images(images: torch.Tensor, homographies: torch.Tensor | np.ndarray,
                size: tuple[int, int] | None = None, mode: str = "bilinear") -> torch.Tensor:
    """Warp (B,C,H,W) by (B,3,3) (or one 3×3 for all) homographies into (B,C,h,w) with `size` = (h, w).

    Each output pixel p samples the input at H⁻¹·p; outside the input is zero.
    """
    b, _, h_in, w_in = images.shape
    h_out, w_out = size or (h_in, w_in)
    hom = torch.as_tensor(homographies, dtype=torch.float64, device=images.device)
    hom = hom.expand(b, 3, 3) if hom.ndim == 2 else hom
    ys, xs = torch.meshgrid(torch.arange(h_out, dtype=torch.float64, device=images.device),
                            torch.arange(w_out, dtype=torch.float64, device=images.device), indexing="ij")
    pixels = torch.stack([xs, ys, torch.ones_like(xs)], dim=-1).view(1, -1, 3)
    source = pixels @ torch.linalg.inv(hom).transpose(1, 2)
    source = source[..., :2] / source[..., 2:3]
    scale = torch.tensor([max(w_in - 1, 1), max(h_in - 1, 1)], dtype=torch.float64, device=images.device)
    grid = (source / scale * 2 - 1).view(b, h_out, w_out, 2).to(images.dtype)
    return F.grid_sample(images, grid, mode=mode, padding_mode="zeros", align_corners=True)


def valid_mask(homographies: torch.Tensor | np.ndarray, batch: int, height: int, width: int,
               device: torch.device | str = "cpu") -> torch.Tensor:
    """(B,1,H,W) 1 where the warped image has content from the source, 0 where it is padding."""
    ones = torch.ones(batch, 1, height, width, device=device)
    return (warp_images(ones, homographies, mode="nearest") > 0.5).float()
