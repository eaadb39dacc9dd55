"""CLEAR-IR on `ir-fusion`'s image: the network sees the frame and the reconstruction from the dots of the last
frames (denoise.fusion), and predicts a residual on that reconstruction (ClearIRConfig.fused_input).

Why: one dark frame holds too little of the scene for any one-frame network (docs/denoiser-dark.md: the clean target
sampled at one frame's dots is held still under monocular SLAM, the samples of 5-10 frames moved into the frame
track). `ir-fusion` gathers those samples from the recording alone (depth odometry on the aligned depth), but its
fill is blotchy and its brightness is the projector's, not the scene's. The network starts from it and learns what
the fill and the IR cannot say alone. Training builds the same fused images from the training recordings, in order,
with the same depth odometry as `slam run` (no simulator poses), so the network learns the registration's errors too.
"""
from __future__ import annotations

import sys
from typing import Iterable

import cv2
import numpy as np
import torch

from datasets.camera import Camera
from denoise.ambient import is_lit
from denoise.base import TorchDenoiser
from denoise.fusion import DotFusion


def fused_images(frames: Iterable[tuple[np.ndarray, np.ndarray | None]], camera: Camera) -> list[np.ndarray]:
    """`ir-fusion`'s image of each (H×W uint8 IR, H×W metres depth or None) of one recording, in order, at the
    images' size (`camera` is scaled to it)."""
    fusion, out = DotFusion(), []
    for ir, depth in frames:
        if (ir.shape[1], ir.shape[0]) != (camera.width, camera.height):
            camera = camera.scaled(ir.shape[1] / camera.width)
        out.append(fusion.denoise_view(ir, depth, camera))
    return out


def resized_view(ir: np.ndarray, depth_m: np.ndarray | None, scale: float) -> tuple[np.ndarray, np.ndarray | None]:
    """IR area-resized and depth nearest-resized by `scale`, as `slam run` resizes what it feeds the frontend."""
    if scale == 1.0:
        return ir, depth_m
    size = (round(ir.shape[1] * scale), round(ir.shape[0] * scale))
    depth = None if depth_m is None else cv2.resize(depth_m, size, interpolation=cv2.INTER_NEAREST)
    return cv2.resize(ir, size, interpolation=cv2.INTER_AREA), depth


class FusionPriorDenoiser(TorchDenoiser):
    """A clear-ir network with `fused_input`, fed each frame with `ir-fusion`'s image of it as the last channel.
    Keeps the fusion's history: call reset() where a new recording starts. A frame without aligned depth (an image,
    a recording without depth) goes to `one_frame` instead, the paper's one-frame network, with a one-line warning
    the first time: without depth there are no fused samples, and the fused network was not trained without them.
    So does a lit frame (denoise.ambient), with a one-line note the first time."""

    uses_depth = True
    without_depth = "fuses no frames: the paper's one-frame network (clear-ir) denoises each frame"

    def __init__(self, name: str, model, one_frame: TorchDenoiser, device: str = "cpu",
                 exposure_mean: float | None = None, exposure_clip: float | None = None):
        super().__init__(name, model, device, exposure_mean=exposure_mean, exposure_clip=exposure_clip)
        self.fusion = DotFusion()
        self.one_frame = one_frame
        self._fused: np.ndarray | None = None
        self._warned = self._warned_lit = False

    def reset(self) -> None:
        super().reset()
        self.fusion.reset()
        self.one_frame.reset()

    def denoise_view(self, image: np.ndarray, depth_m: np.ndarray | None = None, camera=None,
                     t: float | None = None) -> np.ndarray:
        if depth_m is None or camera is None:
            self.fusion.reset()  # the history is of frames before a gap in the depth: gone stale
            return self(image)
        image = self._checked(image)
        if is_lit(image):  # ambient light shows the whole scene: the fused dots would only replace
            self.fusion.reset()  # it (SSIM 0.76 against the paper network's 0.95, docs/denoiser-dark.md); the history
            if not self._warned_lit:  # restarts when the lights go out
                self._warned_lit = True
                print(f"{self.name}: lit frames (ambient light between the dots): the paper's one-frame network "
                      f"({self.one_frame.name}) denoises them", file=sys.stderr)
            return self.one_frame(image)
        self._fused = self.fusion.denoise_view(image, depth_m, camera, t)
        try:
            return self(image)
        finally:
            self._fused = None

    def _denoise(self, image: np.ndarray) -> np.ndarray:
        if self._fused is not None:
            return super()._denoise(image)
        if not self._warned:
            self._warned = True
            print(f"{self.name}: a frame without aligned depth: the paper's one-frame network ({self.one_frame.name}) "
                  "denoises it", file=sys.stderr)
        return self.one_frame(image)

    def _to_tensor(self, image: np.ndarray) -> torch.Tensor:
        x = super()._to_tensor(image)  # the frame, brought to the network's exposure
        prior = torch.from_numpy(np.ascontiguousarray(self._fused)).to(self.device).float().div_(255.0)
        return torch.cat([x, prior[None, None]], dim=1)
