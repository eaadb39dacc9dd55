"""The denoiser's training loss, every term restricted to pixels that have a target.

L = α·MAE + β·(1 − SSIM) + γ·L1(Laplacian) + δ·L1(Sobel gradients) + ε·perceptual + ζ·TV

The target (colour warped into IR1) exists only where depth was valid, in view and unoccluded: `mask` (B,1,H,W)
marks those pixels. Local terms are averaged over mask pixels whose whole stencil is valid; SSIM uses mask-weighted
local statistics; the perceptual term compares features of the prediction pasted into the target at invalid pixels,
so invalid content can never contribute a difference.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from datasets.errors import InputError
from denoise.perceptual import DEFAULT_EXTRACTOR, make_feature_extractor

SSIM_C1 = 0.01 ** 2  # (K1·L)² with K1 = 0.01, L = 1 (Wang et al. 2004)
SSIM_C2 = 0.03 ** 2  # (K2·L)² with K2 = 0.03


@dataclass(frozen=True)
class DenoiseLossConfig:
    """Term weights; SSIM and perceptual dominate, the structural L1 terms keep edges sharp, TV is a light
    regulariser. MAE:SSIM at 0.15:0.85 is the mix Zhao et al. 2017 ("Loss functions for image restoration") found best.

    Measured (bench/denoise_loss_ablation.py, bench/results/denoise-loss-ablation/: 282 steps from scratch, one seed,
    16 held-out frames): zeroing SSIM or perceptual raises the dot residual 10× and 5× (0.22, 0.12 vs 0.022), equal
    weights 2.3× (0.051); no single-term change beats these weights on both fitted SSIM and dot residual by more than
    the run-to-run noise a single seed allows, so they stay."""

    mae: float = 0.15  # α
    ssim: float = 0.85  # β
    laplacian: float = 0.1  # γ
    sobel: float = 0.1  # δ
    perceptual: float = 0.5  # ε
    tv: float = 0.01  # ζ
    perceptual_extractor: str = DEFAULT_EXTRACTOR
    perceptual_weights: str | None = None


LOSS_TERMS = ("mae", "ssim", "laplacian", "sobel", "perceptual", "tv")  # the weight fields of DenoiseLossConfig


def parse_loss_weights(text: str, flag: str = "--loss-weights") -> dict[str, float]:
    """`mae=0.15,ssim=0.85,...` (any subset of LOSS_TERMS) → {term: weight}; InputError naming `flag` otherwise."""
    weights: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in LOSS_TERMS:
            raise InputError(f"{flag} {item!r}: expected TERM=WEIGHT with TERM one of {', '.join(LOSS_TERMS)}")
        if name in weights:
            raise InputError(f"{flag}: {name} given twice")
        try:
            weight = float(value)
        except ValueError:
            raise InputError(f"{flag} {item!r}: {value.strip()!r} is not a number") from None
        if not math.isfinite(weight) or weight < 0:
            raise InputError(f"{flag} {item!r}: a weight must be a finite number >= 0")
        weights[name] = weight
    if not weights:
        raise InputError(f"{flag} {text!r}: expected TERM=WEIGHT pairs such as mae=0.15,ssim=0.85")
    return weights


def masked_mean(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Mean of x over pixels weighted by `weight` (broadcast over channels); zero when nothing is valid."""
    weight = weight.expand_as(x)
    return (x * weight).sum() / weight.sum().clamp_min(1.0)


def erode(mask: torch.Tensor, size: int = 3) -> torch.Tensor:
    """Pixels whose size×size neighbourhood is entirely valid."""
    return 1.0 - F.max_pool2d(1.0 - mask, size, stride=1, padding=size // 2)


def _gaussian_window(size: int = 11, sigma: float = 1.5, device=None, dtype=None) -> torch.Tensor:
    r = torch.arange(size, device=device, dtype=dtype) - size // 2
    g = torch.exp(-(r ** 2) / (2 * sigma ** 2))
    g = g / g.sum()
    return (g[:, None] * g[None, :]).view(1, 1, size, size)


def ssim_map(x: torch.Tensor, y: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """SSIM (Wang et al. 2004, 11×11 Gaussian window σ = 1.5) of single-channel images in [0, 1], with local means and
    variances taken over valid pixels only. Returns (SSIM map, weight of the pixels where it is defined)."""
    if mask is None:
        mask = torch.ones_like(x)
    w = _gaussian_window(device=x.device, dtype=x.dtype)
    pad = w.shape[-1] // 2

    def local(t: torch.Tensor) -> torch.Tensor:
        return F.conv2d(t, w, padding=pad)

    support = local(mask)
    norm = support.clamp_min(1e-6)
    mx, my = local(mask * x) / norm, local(mask * y) / norm
    vx = local(mask * x * x) / norm - mx ** 2
    vy = local(mask * y * y) / norm - my ** 2
    cxy = local(mask * x * y) / norm - mx * my
    s = ((2 * mx * my + SSIM_C1) * (2 * cxy + SSIM_C2)) / ((mx ** 2 + my ** 2 + SSIM_C1) * (vx + vy + SSIM_C2))
    return s, mask * (support > 0.5).to(x.dtype)


def ssim(x: torch.Tensor, y: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean SSIM over valid pixels."""
    s, weight = ssim_map(x, y, mask)
    return masked_mean(s, weight)


def _stencil(x: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    return F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), kernel.to(x))


LAPLACIAN = torch.tensor([[0.0, 1.0, 0.0], [1.0, -4.0, 1.0], [0.0, 1.0, 0.0]]).view(1, 1, 3, 3)
SOBEL = torch.stack([
    torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]]),
    torch.tensor([[-1.0, -2.0, -1.0], [0.0, 0.0, 0.0], [1.0, 2.0, 1.0]]),
]).unsqueeze(1) / 8.0


def total_variation(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Anisotropic TV of x over neighbour pairs that are both valid."""
    dh = (x[..., 1:, :] - x[..., :-1, :]).abs()
    dw = (x[..., :, 1:] - x[..., :, :-1]).abs()
    return masked_mean(dh, mask[..., 1:, :] * mask[..., :-1, :]) + masked_mean(dw, mask[..., :, 1:] * mask[..., :, :-1])


class DenoiseLoss(nn.Module):
    """The weighted sum of the six masked terms; `terms` gives each one for logging."""

    def __init__(self, config: DenoiseLossConfig = DenoiseLossConfig()):
        super().__init__()
        self.config = config
        self.extractor = (make_feature_extractor(config.perceptual_extractor, config.perceptual_weights)
                          if config.perceptual > 0 else None)

    def perceptual(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        # Features unit-normalised across channels, then the squared distance (LPIPS without its learned weights,
        # Zhang et al. 2018): 2·(1 − cosine) per pixel, in [0, 2] for ReLU features, whatever a layer's scale.
        composite = pred * mask + target * (1 - mask)
        total = pred.new_zeros(())
        feats_p, feats_t = self.extractor(composite), self.extractor(target)
        for fp, ft in zip(feats_p, feats_t):
            fp = fp / (fp.norm(dim=1, keepdim=True) + 1e-6)
            ft = ft / (ft.norm(dim=1, keepdim=True) + 1e-6)
            total = total + (fp - ft).pow(2).sum(dim=1).mean()
        return total / len(feats_p)

    def terms(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
        mask = mask.to(pred.dtype)
        inner = erode(mask)
        c = self.config
        similarity, support = ssim_map(pred, target, mask)
        out = {
            "mae": masked_mean((pred - target).abs(), mask),
            "ssim": masked_mean(1.0 - similarity, support),
            "laplacian": masked_mean((_stencil(pred, LAPLACIAN) - _stencil(target, LAPLACIAN)).abs(), inner),
            "sobel": masked_mean((_stencil(pred, SOBEL) - _stencil(target, SOBEL)).abs(), inner),
            "tv": total_variation(pred, mask),
        }
        if c.perceptual > 0:
            out["perceptual"] = self.perceptual(pred, target, mask)
        return out

    def forward(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return sum(getattr(self.config, k) * v for k, v in self.terms(pred, target, mask).items())
