"""Augmentation for denoiser training: one random geometric transform (rotation, scale, shear, flips, crop position)
and one brightness gain per sample, applied identically to the input, the target and the mask, so a pair stays a
pair. The transform maps the crop straight from the full frame (one cv2.warpAffine per image), so only the crop's
pixels are ever computed; pixels the crop takes from outside the frame or from invalid target pixels are masked out.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class AugmentConfig:
    rotation_deg: float = 30.0  # uniform in ±rotation_deg
    scale: tuple[float, float] = (0.85, 1.15)
    shear_deg: float = 8.0  # uniform in ±shear_deg
    flips: bool = True  # horizontal and vertical, each with probability 1/2
    brightness: tuple[float, float] = (0.7, 1.3)  # one gain for input and target


def crop_transform(rng: np.random.Generator, image_hw: tuple[int, int], crop: int,
                   config: AugmentConfig | None) -> tuple[np.ndarray, float]:
    """(2×3 affine taking crop pixel coordinates to frame coordinates, brightness gain). Without a config: a plain
    crop at a random position and gain 1 (validation)."""
    h, w = image_hw
    centre = np.array([rng.uniform(min(crop / 2, w / 2), max(w - crop / 2, w / 2)),
                       rng.uniform(min(crop / 2, h / 2), max(h - crop / 2, h / 2))])
    linear = np.eye(2)
    gain = 1.0
    if config is not None:
        angle = np.deg2rad(rng.uniform(-config.rotation_deg, config.rotation_deg))
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        shear = np.array([[1.0, np.tan(np.deg2rad(rng.uniform(-config.shear_deg, config.shear_deg)))], [0.0, 1.0]])
        flip = np.diag([rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0])]) if config.flips else np.eye(2)
        linear = rotation @ shear @ flip * rng.uniform(*config.scale)
        gain = float(rng.uniform(*config.brightness))
    half = (crop - 1) / 2.0
    offset = centre - linear @ np.array([half, half])
    return np.hstack([linear, offset[:, None]]), gain


def warp_crop(image: np.ndarray, affine: np.ndarray, crop: int, border: int = cv2.BORDER_REFLECT_101) -> np.ndarray:
    """The crop×crop crop of `image` under `affine` (crop → frame coordinates), bilinear."""
    return cv2.warpAffine(image, affine, (crop, crop), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=border)


def warp_mask(mask: np.ndarray, affine: np.ndarray, crop: int) -> np.ndarray:
    """Crop pixels whose whole bilinear footprint is valid and inside the frame."""
    warped = cv2.warpAffine(mask.astype(np.float32), affine, (crop, crop),
                            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=0)
    return warped > 0.999
