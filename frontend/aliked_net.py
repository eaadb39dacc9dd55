"""ALIKED's network (Zhao et al., IEEE TIM 2023) in plain torch, laid out so the published weight files load unchanged.

The deformable convolutions sample with `grid_sample` (bilinear, zero outside the map) instead of torchvision's
deform_conv2d: torchvision does not load beside the CPU torch here, and grid_sample exports to ONNX.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

PAD_TO = 32  # the encoder pools by 2, 4 and 4 and the upsampling must land on the padded size exactly


def pixel_grid(x: torch.Tensor, y: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """(..., 2) grid_sample coordinates (align_corners=False) of pixel positions x, y; pixel centres at integers."""
    return torch.stack([(2 * x + 1) / width - 1, (2 * y + 1) / height - 1], dim=-1)


def deform_conv2d(x: torch.Tensor, offset: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Deformable convolution (DCNv1, Dai et al. 2017), stride 1, same padding, no bias, one offset group.

    offset (B, 2·k², H, W) holds a (dy, dx) per tap, tap-major (torchvision's order). Each output pixel's k×k taps
    are sampled bilinearly into a k×k block of a (kH, kW) image, which the kernel then convolves with stride k: the
    kernel keeps its shape, so the graph exports to ONNX.
    """
    b, c, h, w = x.shape
    k = weight.shape[-1]
    offset = offset.view(b, k, k, 2, h, w)
    r = torch.arange(k, dtype=x.dtype, device=x.device) - k // 2
    rows = torch.arange(h, dtype=x.dtype, device=x.device).view(1, 1, 1, h, 1)
    cols = torch.arange(w, dtype=x.dtype, device=x.device).view(1, 1, 1, 1, w)
    y = rows + r.view(1, k, 1, 1, 1) + offset[:, :, :, 0]  # (b, ki, kj, h, w)
    x_ = cols + r.view(1, 1, k, 1, 1) + offset[:, :, :, 1]
    # output pixel (i, j)'s tap (ki, kj) goes to row i·k + ki, column j·k + kj
    grid = pixel_grid(x_, y, w, h).permute(0, 3, 1, 4, 2, 5).reshape(b, h * k, w * k, 2)
    sampled = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    return F.conv2d(sampled, weight, stride=k)


class DeformConv2d(nn.Module):
    """3×3 deformable convolution whose offsets a plain convolution predicts, clamped as ALIKED does (to a quarter
    of the map's longer side)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.offset_conv = nn.Conv2d(in_channels, 2 * kernel_size ** 2, kernel_size, padding=kernel_size // 2)
        self.regular_conv = nn.Conv2d(in_channels, out_channels, kernel_size, padding=kernel_size // 2, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        limit = max(x.shape[-2:]) / 4.0
        return deform_conv2d(x, self.offset_conv(x).clamp(-limit, limit), self.regular_conv.weight)


class Block(nn.Module):
    """Two 3×3 convolutions with batch norm and SELU; residual ones add a 1×1 projection of the input (ResNet)."""

    def __init__(self, in_channels: int, out_channels: int, *, deformable: bool, residual: bool) -> None:
        super().__init__()

        def conv(cin: int, cout: int) -> nn.Module:
            return DeformConv2d(cin, cout) if deformable else nn.Conv2d(cin, cout, 3, padding=1, bias=False)

        self.conv1 = conv(in_channels, out_channels)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.conv2 = conv(out_channels, out_channels)
        self.bn2 = nn.BatchNorm2d(out_channels)
        self.downsample = nn.Conv2d(in_channels, out_channels, 1) if residual else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.selu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.selu(y + self.downsample(x)) if self.downsample is not None else F.selu(y)


def padding(height: int, width: int) -> tuple[int, int, int, int]:
    """(top, bottom, left, right) replicate padding that takes an image to multiples of PAD_TO, split evenly."""
    ph, pw = (-height) % PAD_TO, (-width) % PAD_TO
    return ph // 2, ph - ph // 2, pw // 2, pw - pw // 2


def bilinear_rows(x: torch.Tensor, y: torch.Tensor, width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """For real positions x, y (P,) on a width×height grid: the row-major indices (P, 4) of their four neighbours
    and bilinear weights (P, 4), zero for a neighbour outside the grid (grid_sample's zeros padding)."""
    x0, y0 = x.floor()[:, None], y.floor()[:, None]
    cx = torch.cat([x0, x0 + 1, x0, x0 + 1], dim=1)
    cy = torch.cat([y0, y0, y0 + 1, y0 + 1], dim=1)
    weight = (1 - (x[:, None] - cx).abs()) * (1 - (y[:, None] - cy).abs())
    weight = weight * ((cx >= 0) & (cx <= width - 1) & (cy >= 0) & (cy <= height - 1))
    return (cy.clamp(0, height - 1) * width + cx.clamp(0, width - 1)).long(), weight


def weighted_rows(table: torch.Tensor, rows: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """(P, C): each position's rows of `table` (R, C) summed with their weights, in one pass (no gathered copy)."""
    return F.embedding_bag(rows, table, per_sample_weights=weight.to(table.dtype), mode="sum")


def distinct_features(stages: list[torch.Tensor], pixels: torch.Tensor, height: int,
                      width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit-norm feature vectors at integer image pixels (P, 2) xy of one image, once per distinct pixel (a
    keypoint's samples share most of their pixels with its neighbours'): (features (D, dim), index (P,) into them).

    ALIKED's feature map is the four stages (C, ·, ·) of the padded image, bilinearly upsampled (align_corners) to
    full resolution and concatenated; this evaluates it only where the descriptor head reads it.
    """
    distinct, index = torch.unique(pixels[:, 1] * width + pixels[:, 0], return_inverse=True)
    top, _, left, _ = padding(height, width)
    px, py = (distinct % width + left).to(stages[0].dtype), (distinct // width + top).to(stages[0].dtype)
    full_h, full_w = stages[0].shape[-2:]
    grid = torch.stack([px * (2 / max(full_w - 1, 1)) - 1, py * (2 / max(full_h - 1, 1)) - 1], dim=-1)
    parts = [stages[0].permute(1, 2, 0)[py.long(), px.long()]] + [
        F.grid_sample(stage[None], grid.view(1, 1, -1, 2), mode="bilinear", align_corners=True)[0, :, 0].t()
        for stage in stages[1:]]
    features = torch.cat(parts, dim=1)
    return features * torch.rsqrt((features * features).sum(1, keepdim=True).clamp_min(1e-24)), index


def features_at(stages: list[torch.Tensor], pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Unit-norm feature vectors (P, dim) at integer image pixels (P, 2) xy of one image."""
    features, index = distinct_features(stages, pixels, height, width)
    return features[index]


def bilinear_features(stages: list[torch.Tensor], x: torch.Tensor, y: torch.Tensor, height: int,
                      width: int) -> torch.Tensor:
    """Feature vectors (..., dim) at real pixel positions x, y (same shape): bilinear in the unit-norm feature map,
    zero outside the image (grid_sample's zeros padding)."""
    rows, weight = bilinear_rows(x.reshape(-1), y.reshape(-1), width, height)
    pixels = torch.stack([rows % width, rows // width], dim=-1).reshape(-1, 2)
    features, index = distinct_features(stages, pixels, height, width)
    return weighted_rows(features, index.view(-1, 4), weight).view(*x.shape, -1)


class SDDH(nn.Module):
    """Sparse deformable descriptor head: per keypoint, a small network on its 3×3 feature patch predicts M sample
    positions; the features there, through a shared 1×1 layer and SELU, are aggregated by one learned C×C matrix per
    position into the descriptor. Only keypoints are described, so the cost scales with their count, not the image.
    """

    def __init__(self, dim: int, positions: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.kernel_size = kernel_size
        self.offset_conv = nn.Sequential(nn.Conv2d(dim, 2 * positions, kernel_size), nn.SELU(),
                                         nn.Conv2d(2 * positions, 2 * positions, 1))
        self.sf_conv = nn.Conv2d(dim, dim, 1, bias=False)
        self.agg_weights = nn.Parameter(torch.zeros(positions, dim, dim))

    def forward(self, stages: list[torch.Tensor], keypoints: torch.Tensor, height: int, width: int) -> torch.Tensor:
        """One image's stages (AlikedNet), (N,2) pixel xy keypoints of the H×W image → (N, dim) unit descriptors."""
        n, positions, k = len(keypoints), self.agg_weights.shape[0], self.kernel_size
        centre = keypoints.long()
        r = torch.arange(-(k // 2), k // 2 + 1, device=keypoints.device)
        cx = centre[:, 0].clamp(k // 2, width - 1 - k // 2)[:, None, None] + r[None, None, :]
        cy = centre[:, 1].clamp(k // 2, height - 1 - k // 2)[:, None, None] + r[None, :, None]
        pixels = torch.stack(torch.broadcast_tensors(cx, cy), dim=-1).reshape(-1, 2)  # (N·k·k, 2), row-major
        patches = features_at(stages, pixels, height, width).view(n, k, k, -1).permute(0, 3, 1, 2)
        limit = max(height, width) / 4.0
        offset = self.offset_conv(patches).clamp(-limit, limit).view(n, 2, positions)
        x = keypoints[:, 0:1] + offset[:, 0]  # (N, M): the first M channels move x, the next M move y
        y = keypoints[:, 1:2] + offset[:, 1]
        sampled = bilinear_features(stages, x, y, height, width)  # (N, M, C)
        projected = F.selu(sampled @ self.sf_conv.weight[:, :, 0, 0].t())  # (N, M, C)
        return F.normalize(projected.reshape(n, -1) @ self.agg_weights.reshape(-1, self.agg_weights.shape[-1]), dim=1)


@dataclass(frozen=True)
class AlikedConfig:
    """Channel widths of the four encoder stages, descriptor size and SDDH sample positions (t16: 8 16 32 64 64 16)."""

    c1: int
    c2: int
    c3: int
    c4: int
    dim: int
    positions: int

    @staticmethod
    def from_state(state: Mapping[str, torch.Tensor]) -> AlikedConfig:
        """The configuration a weight file was trained with, read off its tensor shapes (KeyError if not ALIKED)."""
        return AlikedConfig(c1=state["block1.conv1.weight"].shape[0], c2=state["block2.conv1.weight"].shape[0],
                            c3=state["block3.conv1.regular_conv.weight"].shape[0],
                            c4=state["block4.conv1.regular_conv.weight"].shape[0],
                            dim=state["desc_head.sf_conv.weight"].shape[0],
                            positions=state["desc_head.agg_weights"].shape[0])


class AlikedNet(nn.Module):
    """Encoder at 1, 1/2, 1/8, 1/32 resolution (deformable in the last two), each stage projected to dim/4; their
    upsampled concatenation is the full-resolution feature map, which a small head turns into the score map."""

    def __init__(self, config: AlikedConfig) -> None:
        super().__init__()
        c1, c2, c3, c4, dim = config.c1, config.c2, config.c3, config.c4, config.dim
        self.block1 = Block(3, c1, deformable=False, residual=False)
        self.block2 = Block(c1, c2, deformable=False, residual=True)
        self.block3 = Block(c2, c3, deformable=True, residual=True)
        self.block4 = Block(c3, c4, deformable=True, residual=True)
        self.conv1, self.conv2, self.conv3, self.conv4 = (nn.Conv2d(c, dim // 4, 1, bias=False)
                                                          for c in (c1, c2, c3, c4))
        self.score_head = nn.Sequential(nn.Conv2d(dim, 8, 1, bias=False), nn.SELU(),
                                        nn.Conv2d(8, 4, 3, padding=1, bias=False), nn.SELU(),
                                        nn.Conv2d(4, 4, 3, padding=1, bias=False), nn.SELU(),
                                        nn.Conv2d(4, 1, 3, padding=1, bias=False))
        self.desc_head = SDDH(dim, config.positions)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """(B,3,H,W) in [0,1] → score map (B,1,H,W) in (0,1), and the four projected stages of the padded image
        (B, dim/4, ·, ·) from which features_at reads the feature map.

        The score head's first layer (1×1) is applied to each stage before upsampling, not to the upsampled
        concatenation: both are linear, so the result is the same, with 8 channels upsampled instead of dim.
        """
        h, w = image.shape[-2:]
        top, bottom, left, right = padding(h, w)
        x = F.pad(image, (left, right, top, bottom), mode="replicate") if top + bottom + left + right else image
        x1 = self.block1(x)
        x2 = self.block2(F.avg_pool2d(x1, 2))
        x3 = self.block3(F.avg_pool2d(x2, 4))
        x4 = self.block4(F.avg_pool2d(x3, 4))
        stages = [F.selu(conv(stage)) for conv, stage in
                  ((self.conv1, x1), (self.conv2, x2), (self.conv3, x3), (self.conv4, x4))]
        first = [w.contiguous() for w in self.score_head[0].weight.split(stages[0].shape[1], dim=1)]
        size = x1.shape[-2:]
        head = F.conv2d(stages[0], first[0]) + sum(
            F.interpolate(F.conv2d(stage, weight), size=size, mode="bilinear", align_corners=True)
            for stage, weight in zip(stages[1:], first[1:]))
        scores = torch.sigmoid(self.score_head[1:](head))
        return scores[..., top:top + h, left:left + w], stages
