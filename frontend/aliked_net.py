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

    offset (B, 2·k², H, W) holds a (dy, dx) per tap, tap-major (torchvision's order); each input channel is sampled
    bilinearly at the shifted taps and the kernel weights the samples, as one 1×1 convolution over channel × tap.
    """
    b, c, h, w = x.shape
    k = weight.shape[-1]
    offset = offset.view(b, k * k, 2, h, w)
    r = torch.arange(k, dtype=x.dtype, device=x.device) - k // 2
    tap_dy, tap_dx = (t.reshape(1, k * k, 1, 1) for t in torch.meshgrid(r, r, indexing="ij"))
    rows = torch.arange(h, dtype=x.dtype, device=x.device).view(1, 1, h, 1)
    cols = torch.arange(w, dtype=x.dtype, device=x.device).view(1, 1, 1, w)
    grid = pixel_grid(cols + tap_dx + offset[:, :, 1], rows + tap_dy + offset[:, :, 0], w, h)
    sampled = F.grid_sample(x, grid.view(b, k * k * h, w, 2), mode="bilinear", padding_mode="zeros",
                            align_corners=False)  # (b, c, k²·h, w): channel-major, tap-minor once reshaped
    return F.conv2d(sampled.view(b, c * k * k, h, w), weight.reshape(weight.shape[0], c * k * k, 1, 1))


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

    def forward(self, features: torch.Tensor, keypoints: torch.Tensor) -> torch.Tensor:
        """(C,H,W) feature map, (N,2) pixel xy → (N,C) unit descriptors."""
        c, h, w = features.shape
        n, positions = len(keypoints), self.agg_weights.shape[0]
        half = self.kernel_size // 2
        centre = keypoints.long()
        r = torch.arange(-half, half + 1, device=features.device)
        cx = centre[:, 0].clamp(half, w - 1 - half)[:, None] + r  # (N, k)
        cy = centre[:, 1].clamp(half, h - 1 - half)[:, None] + r
        patches = features[:, cy[:, :, None], cx[:, None, :]].permute(1, 0, 2, 3)  # (N, C, k, k)
        offset = self.offset_conv(patches).clamp(-max(h, w) / 4.0, max(h, w) / 4.0).view(n, 2, positions)
        x = keypoints[:, 0:1] + offset[:, 0]  # (N, M): the first M channels move x, the next M move y
        y = keypoints[:, 1:2] + offset[:, 1]
        sampled = F.grid_sample(features[None], pixel_grid(x, y, w, h)[None], mode="bilinear",
                                padding_mode="zeros", align_corners=False)[0]  # (C, N, M)
        projected = F.selu(torch.einsum("dc,cnm->nmd", self.sf_conv.weight[:, :, 0, 0], sampled))
        return F.normalize(torch.einsum("nmc,mcd->nd", projected, self.agg_weights), dim=1)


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
    """Encoder at 1, 1/2, 1/8, 1/32 resolution (deformable in the last two), each stage projected to dim/4, upsampled
    and concatenated into a full-resolution feature map; a small head turns it into the score map."""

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

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,3,H,W) in [0,1] → score map (B,1,H,W) in (0,1), unit-norm feature map (B,dim,H,W)."""
        h, w = image.shape[-2:]
        ph, pw = (-h) % PAD_TO, (-w) % PAD_TO
        top, left = ph // 2, pw // 2
        x = F.pad(image, (left, pw - left, top, ph - top), mode="replicate") if ph or pw else image
        x1 = self.block1(x)
        x2 = self.block2(F.avg_pool2d(x1, 2))
        x3 = self.block3(F.avg_pool2d(x2, 4))
        x4 = self.block4(F.avg_pool2d(x3, 4))
        size = x1.shape[-2:]
        stages = [F.selu(self.conv1(x1))] + [
            F.interpolate(F.selu(conv(stage)), size=size, mode="bilinear", align_corners=True)
            for conv, stage in ((self.conv2, x2), (self.conv3, x3), (self.conv4, x4))]
        features = torch.cat(stages, dim=1)
        scores = torch.sigmoid(self.score_head(features))
        features = F.normalize(features, dim=1)
        return scores[..., top:top + h, left:left + w], features[..., top:top + h, left:left + w]
