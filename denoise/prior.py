"""The classical reconstruction CLEAR-IR predicts a residual on (`ClearIRConfig.prior`), as a differentiable torch
module so it trains, exports to ONNX and runs inside the network.

Why: in the dark a paired loss makes flat grey the safe answer, and a network that starts from nothing learns that
first (on reserved ELL scenes the paper's architecture answers with about 7 grey levels). A network that outputs
`prior + residual` with its residual starting at zero outputs the classical image before it has
learnt anything, and training can only move it from there.

The reconstruction is `denoise.classical.remove_dots` written in torch ops: the grey opening (the image between the
dots) where ambient light dominates, a normalised convolution of the dots' peak values (Knutsson & Westin 1993)
where the dots dominate, blended by their local ratio. Two changes make it ONNX- and batch-friendly: square
structuring elements instead of disks, and the envelope's brightness matched to the floor's by a mean over the lit
pixels instead of a median; and the result is scaled to one mean brightness (PRIOR_MEAN). Kernel sizes are the
640×480 ones times `pixel_scale` (0.5 for the 320×240 frames that `slam run` feeds the learned denoisers).
"""
from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from denoise.classical import (DOT_SPACING_KERNEL, INTERPOLATION_SIGMA, PEAK_MIN_CONTRAST, RATIO_SIGMA,
                               TOPHAT_KERNEL)

PEAK_WINDOW = 5  # px at 640×480: a dot is the brightest pixel of this window
PEAK_SMOOTHING_SIGMA = 1.0  # px at 640×480
MIN_LIT_PIXELS = 100  # fewer ambient-lit pixels than this: the envelope keeps its own brightness
PRIOR_MEAN = 0.45  # the reconstruction is scaled to this mean: the dots' envelope of a dark frame comes out near 0.7
# and a lit frame's floor near 0.35, so without it the residual must first learn each light level's brightness (a
# fine-tune from the paper's weights answered ELL frames with near-white after one epoch)


def gaussian_blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of (B,1,H,W), borders replicated."""
    radius = max(1, math.ceil(3.0 * sigma))
    taps = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    kernel = torch.exp(-0.5 * (taps / sigma) ** 2)
    kernel = kernel / kernel.sum()
    x = F.conv2d(F.pad(x, (radius, radius, 0, 0), mode="replicate"), kernel.view(1, 1, 1, -1))
    return F.conv2d(F.pad(x, (0, 0, radius, radius), mode="replicate"), kernel.view(1, 1, -1, 1))


def dilate(x: torch.Tensor, size: int) -> torch.Tensor:
    return F.max_pool2d(x, size, stride=1, padding=size // 2)


def erode(x: torch.Tensor, size: int) -> torch.Tensor:
    return -F.max_pool2d(-x, size, stride=1, padding=size // 2)


def opening(x: torch.Tensor, size: int) -> torch.Tensor:
    """Grey opening with a size×size square: removes bright detail narrower than the square (the dots)."""
    return dilate(erode(x, size), size)


def _odd(size: float) -> int:
    return max(3, 2 * int(round((size - 1) / 2)) + 1)


class ClassicalPrior(nn.Module):
    """(B,1,H,W) emitter-dotted IR in [0, 1] → (B,1,H,W) dot-free reconstruction in [0, 1]. No parameters."""

    def __init__(self, pixel_scale: float = 1.0):
        super().__init__()
        s = pixel_scale
        self.peak_window = _odd(PEAK_WINDOW * s)
        self.tophat = _odd(TOPHAT_KERNEL * s)
        self.floor = _odd(DOT_SPACING_KERNEL * s)
        self.peak_sigma = max(0.5, PEAK_SMOOTHING_SIGMA * s)
        self.envelope_sigma = INTERPOLATION_SIGMA * s
        self.ratio_sigma = RATIO_SIGMA * s
        self.min_contrast = PEAK_MIN_CONTRAST / 255.0
        self.min_lit = MIN_LIT_PIXELS * s * s

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        smooth = gaussian_blur(x, self.peak_sigma)
        is_peak = smooth >= dilate(smooth, self.peak_window)
        bright = (x - opening(x, self.tophat)) > self.min_contrast
        certainty = (is_peak & bright).to(x.dtype)
        envelope = (gaussian_blur(smooth * certainty, self.envelope_sigma)
                    / gaussian_blur(certainty, self.envelope_sigma).clamp_min(1e-3))
        floor = opening(x, self.floor)
        ambient_fraction = (gaussian_blur(floor, self.ratio_sigma)
                            / gaussian_blur(envelope, self.ratio_sigma).clamp_min(1.0 / 255.0))
        weight = ((ambient_fraction - 0.15) / 0.35).clamp(0.0, 1.0)
        lit = (weight > 0.5).to(x.dtype)
        lit_count = lit.sum(dim=(2, 3), keepdim=True)
        lit_mean = (ambient_fraction * lit).sum(dim=(2, 3), keepdim=True) / lit_count.clamp_min(1.0)
        scale = torch.where(lit_count > self.min_lit, lit_mean, torch.ones_like(lit_mean))
        reconstruction = weight * floor + (1.0 - weight) * scale * envelope
        brightness = reconstruction.mean(dim=(2, 3), keepdim=True).clamp_min(1.0 / 255.0)
        return (reconstruction * (PRIOR_MEAN / brightness)).clamp(0.0, 1.0)
