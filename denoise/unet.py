"""The U-Net baseline of the CLEAR-IR paper: CLEAR-IR's context stream alone, with the same refinement head.

Cost at 640×480, one grey channel (`python -m bench.denoise_latency`, MACs by denoise.macs' forward hooks):
1,929,633 parameters, 44.45 GMACs (44,448,153,600 multiply-accumulates) per frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from denoise.blocks import ContextStream, RefinementHead


@dataclass(frozen=True)
class UNetConfig:
    widths: tuple[int, ...] = (32, 64, 128)
    dropout: float = 0.2
    head_hidden: int = 16
    exposure_mean: float | None = None  # input frames are scaled to this mean first (denoise.exposure); None: off,
    # as in weights files from before it existed (training sets it: TrainConfig.exposure_mean)
    exposure_clip: float | None = None  # the gain is capped so that this quantile (%) does not clip; None: uncapped
    input_frames: int = 1  # the frame and the input_frames - 1 before it, stacked as channels (newest first): the
    # projector's dots ride with the camera while the scene moves, so earlier frames saw other parts of it lit


class UNet(nn.Module):
    """Emitter-dotted IR (B,F,H,W) in [0, 1], F = config.input_frames → clean intensity of the newest frame
    (B,1,H,W) in [0, 1]; H, W multiples of 8."""

    def __init__(self, config: UNetConfig = UNetConfig()):
        super().__init__()
        self.config = config
        self.context = ContextStream(config.input_frames, config.widths, config.dropout)
        self.head = RefinementHead(config.widths[0], config.head_hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features, _ = self.context(x)
        return self.head(features)
