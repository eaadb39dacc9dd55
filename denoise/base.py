"""The one denoiser interface: a uint8 frame in, a clean greyscale uint8 frame out, whatever the method.

IR methods take the H×W uint8 IR1 image; the RGB methods (clahe, retinex, zero-dce, llformer, cidnet;
`input_stream == "color"`) take the H×W×3 uint8 RGB colour image, and accept a grey one too. Every method returns
H×W uint8 at the input's size. Learned models need sizes that are multiples of 8 (three 2×2 poolings):
`TorchDenoiser` pads the input by reflection up to the next multiple of 8 and crops the output back, so any
resolution works. A multi-frame model (input_frames > 1) remembers the frames it was given: call `reset()` where
a new recording starts.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from datasets.errors import InputError
from datasets.frame import Frame
from denoise.exposure import exposure_gain

MULTIPLE = 8


def to_grey(image: np.ndarray) -> np.ndarray:
    """H×W or H×W×3 RGB uint8 → H×W uint8 (ITU-R BT.601 luma, as OpenCV computes it)."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def pad_to_multiple(x: torch.Tensor, multiple: int = MULTIPLE) -> tuple[torch.Tensor, tuple[int, int]]:
    """Pad (B,C,H,W) at the bottom and right up to multiples of `multiple`, by reflection (replication where the
    image is too small to reflect along that axis); returns the padded tensor and the original (H, W) to crop back to."""
    h, w = x.shape[-2:]
    pad_h, pad_w = -h % multiple, -w % multiple
    if pad_w:
        x = F.pad(x, (0, pad_w, 0, 0), mode="reflect" if pad_w < w else "replicate")
    if pad_h:
        x = F.pad(x, (0, 0, 0, pad_h), mode="reflect" if pad_h < h else "replicate")
    return x, (h, w)


class Denoiser(ABC):
    """A preprocessing method for the frontend; `name` is what the command line calls it."""

    name: ClassVar[str]
    input_stream: ClassVar[str] = "ir"  # which Frame image it consumes: "ir" or "color"
    uses_depth: ClassVar[bool] = False  # denoise_view reads the frame's depth (the recording must decode it)
    without_depth: ClassVar[str] = ""  # for those that do: what they do with a frame that has none

    def __call__(self, image: np.ndarray) -> np.ndarray:
        image = self._checked(image)
        out = self._denoise(image)
        assert out.shape == image.shape[:2] and out.dtype == np.uint8
        return out

    def denoise_view(self, image: np.ndarray, depth_m: np.ndarray | None = None, camera=None,
                     t: float | None = None) -> np.ndarray:
        """Denoise `image` given what else the recording knows of the view: its aligned depth (H×W metres at the
        image's size, 0 = none), camera (datasets.camera.Camera) and stamp (s). Only methods that fuse frames use
        them (the stamp: a memory measured in time, not frames)."""
        return self(image)

    def _checked(self, image: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        if image.dtype != np.uint8 or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            raise InputError(f"{self.name}: expected an H×W or H×W×3 uint8 image, got {image.dtype} {image.shape}")
        if min(image.shape[:2]) < 1:
            raise InputError(f"{self.name}: empty image {image.shape}")
        return image

    def reset(self) -> None:
        """A new recording starts: forget earlier frames (only multi-frame models keep any)."""

    def denoise_frame(self, frame: Frame) -> np.ndarray:
        """Denoise the stream of `frame` this method consumes."""
        image = frame.color if self.input_stream == "color" else frame.ir
        if image is None:
            raise InputError(f"{self.name}: frame {frame.index} has no {self.input_stream} image")
        return self(image)

    @abstractmethod
    def _denoise(self, image: np.ndarray) -> np.ndarray:
        """uint8 H×W (or H×W×3 RGB) → uint8 H×W grey."""


class Identity(Denoiser):
    """`raw`: the IR frame as it is (the paper's raw-IR baseline)."""

    name = "raw"

    def _denoise(self, image: np.ndarray) -> np.ndarray:
        return to_grey(image)


class TorchDenoiser(Denoiser):
    """Runs an image-to-image network (B,C,H,W) in [0, 1] → (B,1,H,W) in [0, 1] on one frame. With
    `input_frames` > 1 (grey input) the channels are this frame and the ones before it, newest first; until that
    many have been seen (and after a change of size) the oldest one stands in for those missing."""

    def __init__(self, name: str, model: nn.Module, device: str = "cpu", input_stream: str = "ir",
                 exposure_mean: float | None = None, input_frames: int = 1, exposure_clip: float | None = None):
        self.name = name
        self.exposure_mean = exposure_mean  # the input normalisation the network was trained with
        self.exposure_clip = exposure_clip
        self.input_stream = input_stream
        self.input_frames = input_frames
        self.in_channels = 3 if input_stream == "color" else input_frames
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self._history: list[np.ndarray] = []  # the grey frames before this one, newest first

    def reset(self) -> None:
        self._history = []

    def _stacked(self, grey: np.ndarray) -> np.ndarray:
        """H×W×input_frames: `grey` and the frames before it; remembers `grey` for the next call."""
        if self._history and self._history[0].shape != grey.shape:
            self._history = []
        frames = [grey, *self._history]
        frames += [frames[-1]] * (self.input_frames - len(frames))
        self._history = frames[:self.input_frames - 1]
        return np.stack(frames, axis=2)

    def _to_tensor(self, image: np.ndarray) -> torch.Tensor:
        if self.input_stream != "color":
            image = self._stacked(to_grey(image)) if self.input_frames > 1 else to_grey(image)[..., None]
        elif image.ndim == 2:
            image = np.repeat(image[..., None], 3, axis=2)
        image = np.require(image, requirements=["C", "W"])  # bag frames are read-only: torch wants a writable array
        x = torch.from_numpy(image).to(self.device)
        gain = exposure_gain(image if self.input_frames == 1 else image[..., 0], self.exposure_mean,  # the newest's
                             self.exposure_clip)
        x = x.permute(2, 0, 1)[None].float().div_(255.0)
        return x.mul_(gain).clamp_(0.0, 1.0) if gain != 1.0 else x

    @torch.inference_mode()
    def padded_input(self, image: np.ndarray) -> torch.Tensor:
        """The network's input for `image` (1,C,H',W'), normalised and padded as it runs: int8 calibration uses it."""
        return pad_to_multiple(self._to_tensor(image))[0]

    @torch.inference_mode()
    def _denoise(self, image: np.ndarray) -> np.ndarray:
        h, w = image.shape[:2]
        y = self.model(self.padded_input(image))[0, 0, :h, :w]
        return y.clamp(0, 1).mul(255.0).round().to(torch.uint8).cpu().numpy()
