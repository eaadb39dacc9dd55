"""CLEAR-IR: the paper's dual-branch denoiser (after DeepMAO's context + overcomplete streams).

Context stream: the U-Net of denoise.blocks (encoder 32-64-128, 2×2 max pooling, dropout 0.2 in the deeper encoder
levels and the bottleneck, transposed-convolution decoder with skip concatenation). Detail stream: the first encoder
block's 32 feature maps through a cheap full-resolution cascade (1×1 squeeze to 8 channels, three 3×3 convolutions,
1×1 expansion; no pooling, stride or resampling), so fine structure such as edges between dots never passes through
the bottleneck. Fusion is additive, F = F_unet + F_detail, followed by the shared refinement head (sigmoid output).

Cost at 640×480, one grey channel (`python -m bench.denoise_latency`, MACs by denoise.macs' forward hooks):
1,931,937 parameters, 45.14 GMACs (45,136,281,600) per frame: the U-Net's 1,929,633 / 44.45 G plus the detail
stream's 2,304 / 0.69 G (+1.5 % MACs). The detail stream is kept this narrow because full-resolution layers are
memory-bound on a CPU: time grows more than MACs do. Measured side by side with the U-Net (`python -m
bench.denoise_latency --rounds 20`, 1 thread, on a shared 2-core machine at load ~3): CPU time 1174 vs 1118 ms,
ratio 1.05 (1.045 per round); wall time ratio 1.06 per round. The budget is 1.1.

With `prior` (a candidate, measured in docs/denoiser-dark.md and not shipped; denoise.prior for why) the network
also sees the classical reconstruction of the frame as an input channel and predicts a residual on it: output =
prior + head, the head's last convolution starting at zero, clamped to [0, 1] only outside training. A residual in
logit space (sigmoid(logit(prior) + head)) trained into saturation: the dark frames' prior spans 0 to 1 (the dots'
1/d² falloff), a residual large enough to lift its dark parts pushed the whole frame to white, where the sigmoid
passes no gradient (one epoch from the paper's weights answered every LL and ELL frame with 1.0). With
`fused_input` the prior is not computed but given, as the input's last channel: `ir-fusion`'s reconstruction from
the dots of the last frames (denoise.fusion_prior). Without either (the shipped weights) it is the paper's one-frame,
IR-only network above.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from denoise.blocks import ContextStream, DetailStream, RefinementHead
from denoise.prior import ClassicalPrior
from denoise.unet import UNet, UNetConfig


@dataclass(frozen=True)
class ClearIRConfig(UNetConfig):
    detail_width: int = 8
    detail_depth: int = 3
    prior: bool = False  # predict a residual on denoise.prior's classical reconstruction (False: the paper's network;
    # weights files from before it existed)
    prior_scale: float = 1.0  # the prior's kernel sizes: those for 640×480 times this (the training frames' scale)
    fused_input: bool = False  # the input's last channel is `ir-fusion`'s image of the frame (denoise.fusion_prior),
    # and the network predicts a residual on it


@dataclass(frozen=True)
class ClearIRFusionConfig(ClearIRConfig):
    """`clear-ir-fusion`: the same network on the frame and `ir-fusion`'s image of it, a residual on that image
    (denoise.fusion_prior), trained toward the NIR target (denoise.sim_targets; docs/denoiser-dark.md)."""

    fused_input: bool = True


@dataclass(frozen=True)
class ClearIRFastConfig(ClearIRConfig):
    """`clear-ir-fast`: the same network, narrower, distilled from the shipped CLEAR-IR (denoise.distil). The widths
    are the widest of the sweep in docs/denoiser-speed.md (`python -m bench.student_sweep`) under 40 ms a 320×240
    frame on one thread (29 ms; 24-48-96 takes 64); the detail stream and head narrow with them.
    483,489 parameters, 2.83 GMACs at 320×240 (a quarter of CLEAR-IR's)."""

    widths: tuple[int, ...] = (16, 32, 64)
    detail_width: int = 4
    head_hidden: int = 8


class ClearIR(UNet):
    """The U-Net (context stream and head) with the detail stream added before the head.
    Emitter-dotted IR (B,F,H,W) in [0, 1], F = config.input_frames (+1 with fused_input) → clean intensity of the newest frame
    (B,1,H,W) in [0, 1]; H, W multiples of 8."""

    def __init__(self, config: ClearIRConfig = ClearIRConfig()):
        super().__init__(config)
        self.detail = DetailStream(config.widths[0], config.detail_width, config.detail_depth)
        self.prior = ClassicalPrior(config.prior_scale) if config.prior else None
        if config.prior or config.fused_input:
            self.context = ContextStream(config.input_frames + 1, config.widths, config.dropout)
            self.head = RefinementHead(config.widths[0], config.head_hidden, sigmoid=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        prior = None
        if self.config.fused_input:
            prior = x[:, -1:]
        elif self.prior is not None:
            prior = self.prior(x[:, :1])
            x = torch.cat([x, prior], dim=1)
        f_unet, first_features = self.context(x)
        detail = self.detail(first_features)
        # Without autograd the sum may overwrite the U-Net features: a fresh full-resolution 32-channel tensor
        # (39 MB at 640×480) costs more time on a CPU than the whole addition.
        fused = f_unet.add_(detail) if not torch.is_grad_enabled() else f_unet + detail
        if prior is None:
            return self.head(fused)
        out = prior + self.head(fused)
        return out if self.training else out.clamp(0.0, 1.0)
