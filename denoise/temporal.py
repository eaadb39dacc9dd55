"""The temporal term of denoiser training: a frame's output error should move with the scene, not ride with the camera.

Between consecutive frames t, t+1 of a recording with depth and ground-truth poses, each IR1 pixel of frame t with
depth is carried into frame t+1 (backprojected, moved by T_cam(t+1)_world · T_world_cam(t), projected) where frame
t+1's depth shows it unoccluded. The term is the masked L1 of e_t − warp(e_t+1), e = output − target: zero for a
perfect denoiser and for any error that moves with the scene, largest for an error fixed in the image, like the
projector-pattern residue that holds the dark output's keypoints back as the camera moves (docs/dark-frames.md).
The poses are training data only; nothing at inference needs them.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from datasets.camera import Camera
from datasets.pairs import OCCLUSION_ABS, OCCLUSION_RELATIVE


def scene_flow(depth: np.ndarray, depth_next: np.ndarray, camera: Camera,
               T_next_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel of a frame lands in the next one: (H×W×2 float32 pixel (x, y) in the next frame, H×W bool
    valid: depth in both frames, in front of and inside the next view, and not hidden there by a nearer surface).
    depth, depth_next: H×W float metres (0 = none), aligned to `camera`; T_next_cam maps the frame's camera
    coordinates into the next frame's."""
    h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    z = depth.ravel().astype(np.float64)
    points = camera.backproject(np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64), z)
    moved = points @ T_next_cam[:3, :3].T + T_next_cam[:3, 3]
    in_front = (z > 0) & (moved[:, 2] > 1e-6)
    landing = np.full((h * w, 2), -1.0)
    landing[in_front] = camera.project(moved[in_front])
    col, row = np.rint(landing[:, 0]).astype(np.int64), np.rint(landing[:, 1]).astype(np.int64)
    inside = in_front & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    seen = np.zeros(h * w)
    seen[inside] = depth_next[row[inside], col[inside]]
    # visible: frame t+1 sees no nearer surface there (the tolerance of datasets.pairs' colour z-buffer)
    visible = inside & (seen > 0) & (moved[:, 2] * (1 - OCCLUSION_RELATIVE) - OCCLUSION_ABS <= seen)
    return landing.reshape(h, w, 2).astype(np.float32), visible.reshape(h, w)


def pixel_grid(landing: np.ndarray, size: int) -> np.ndarray:
    """Pixel coordinates in a size×size crop → grid_sample's [-1, 1] (align_corners=True)."""
    return (landing * (2.0 / (size - 1)) - 1.0).astype(np.float32)


def temporal_consistency(pred: torch.Tensor, pred_next: torch.Tensor, target: torch.Tensor,
                         target_next: torch.Tensor, mask_next: torch.Tensor, grid: torch.Tensor,
                         valid: torch.Tensor) -> torch.Tensor:
    """Mean |e − warp(e_next)| over the valid pixels, e = pred − target (B×1×h×w); grid (B×h×w×2) samples the next
    crop where each pixel of this one lands; valid (B×1×h×w) where it lands, with a target in both crops."""
    warp = dict(mode="bilinear", padding_mode="zeros", align_corners=True)
    error_next = F.grid_sample(pred_next - target_next, grid, **warp)
    landed = F.grid_sample(mask_next.to(pred.dtype), grid, **warp) > 0.999  # whole bilinear footprint has a target
    weight = valid.to(pred.dtype) * landed.to(pred.dtype)
    return ((pred - target) - error_next).abs().mul(weight).sum() / weight.sum().clamp_min(1.0)
