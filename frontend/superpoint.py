"""SuperPoint (DeTone, Malisiewicz, Rabinovich, CVPR-W 2018): the network, its weights loader and the extractor.

The layer names match MagicLeap's published superpoint_v1.pth, so those weights (or ours, saved in the same
layout by frontend.train) load unchanged.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from datasets.errors import InputError
from denoise.weights import read_torch_file
from frontend.features import Features
from frontend.keypoints import cell_heatmap, detect_peaks, sample_descriptors
from frontend.network import NetworkExtractor, NetworkOptions, resolve_device

CELL = 8  # three 2×2 max-pools
# trained here by `slam train-features` (shapes, then joint on training-scene frames); record and sha256 beside it
SHIPPED_WEIGHTS = Path(__file__).resolve().parent / "weights" / "superpoint_joint.pth"
DESCRIPTOR_DIM = 256


class SuperPointNet(nn.Module):
    """Shared VGG-style encoder (64-64-128-128, three max-pools) + 65-way detector head + 256-d descriptor head."""

    def __init__(self) -> None:
        super().__init__()
        c1, c2, c3, c4, c5 = 64, 64, 128, 128, 256
        self.conv1a = nn.Conv2d(1, c1, 3, padding=1)
        self.conv1b = nn.Conv2d(c1, c1, 3, padding=1)
        self.conv2a = nn.Conv2d(c1, c2, 3, padding=1)
        self.conv2b = nn.Conv2d(c2, c2, 3, padding=1)
        self.conv3a = nn.Conv2d(c2, c3, 3, padding=1)
        self.conv3b = nn.Conv2d(c3, c3, 3, padding=1)
        self.conv4a = nn.Conv2d(c3, c4, 3, padding=1)
        self.conv4b = nn.Conv2d(c4, c4, 3, padding=1)
        self.convPa = nn.Conv2d(c4, c5, 3, padding=1)
        self.convPb = nn.Conv2d(c5, CELL * CELL + 1, 1)
        self.convDa = nn.Conv2d(c4, c5, 3, padding=1)
        self.convDb = nn.Conv2d(c5, DESCRIPTOR_DIM, 1)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,1,H,W) in [0,1], H, W multiples of 8 → detector logits (B,65,H/8,W/8), raw descriptors (B,256,H/8,W/8)."""
        x = F.relu(self.conv1a(image))
        x = F.max_pool2d(F.relu(self.conv1b(x)), 2)
        x = F.relu(self.conv2a(x))
        x = F.max_pool2d(F.relu(self.conv2b(x)), 2)
        x = F.relu(self.conv3a(x))
        x = F.max_pool2d(F.relu(self.conv3b(x)), 2)
        x = F.relu(self.conv4a(x))
        x = F.relu(self.conv4b(x))
        logits = self.convPb(F.relu(self.convPa(x)))
        descriptors = self.convDb(F.relu(self.convDa(x)))
        return logits, descriptors


def expected_state_shapes() -> dict[str, tuple[int, ...]]:
    """Parameter names and shapes of the published layout."""
    return {k: tuple(v.shape) for k, v in SuperPointNet().state_dict().items()}


def check_state_dict(state: Mapping[str, Any], source: str) -> dict[str, torch.Tensor]:
    """The state dict if it has exactly the SuperPoint keys and shapes, else InputError naming `source`."""
    expected = expected_state_shapes()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing[:4])}{' …' if len(missing) > 4 else ''}")
        if unexpected:
            parts.append(f"unexpected {', '.join(map(str, unexpected[:4]))}{' …' if len(unexpected) > 4 else ''}")
        raise InputError(f"{source}: not SuperPoint weights ({'; '.join(parts)})")
    for key, shape in expected.items():
        value = state[key]
        if not isinstance(value, torch.Tensor) or tuple(value.shape) != shape:
            got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
            raise InputError(f"{source}: SuperPoint weight {key} has shape {got}, expected {shape}")
    return {k: state[k].float() for k in expected}


def load_superpoint_state(path: str | Path) -> dict[str, torch.Tensor]:
    """Read and check a weights file (a bare state dict, or a frontend.train checkpoint holding one under "model")."""
    state = read_torch_file(path, "SuperPoint weights file")
    if isinstance(state, Mapping) and isinstance(state.get("model"), Mapping):
        state = state["model"]
    if not isinstance(state, Mapping):
        raise InputError(f"{path}: expected a state dict, found a {type(state).__name__}")
    return check_state_dict(state, str(path))


def random_superpoint(seed: int = 0) -> SuperPointNet:
    """A randomly initialised network, reproducible, for timing and as the start of training."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return SuperPointNet()


def pad_to_cell(images: torch.Tensor) -> torch.Tensor:
    """Replicate-pad (B,1,H,W) on the bottom/right to multiples of the 8-pixel cell (keeps the cell grid in place)."""
    h, w = images.shape[-2:]
    ph, pw = (-h) % CELL, (-w) % CELL
    return F.pad(images, (0, pw, 0, ph), mode="replicate") if ph or pw else images


@dataclass(frozen=True)
class SuperPointOptions(NetworkOptions):
    """SuperPoint scores are cell-softmax probabilities: 0.005 is the SuperGlue default threshold."""

    subpixel: bool = True


class SuperPointExtractor(NetworkExtractor):
    """Keypoints from the detector heatmap (max-pool NMS, parabola sub-pixel), descriptors sampled from the 1/8 map.

    weights: a superpoint_v1.pth-layout file (default: the shipped one), a state dict, "random" (timing, tests), or
    a SuperPointNet, which is then shared (put in eval mode and channels-last) rather than copied.
    """

    name = "superpoint"
    binary = False
    descriptor_dim = DESCRIPTOR_DIM
    Options = SuperPointOptions

    def __init__(self, weights: str | Path | Mapping[str, torch.Tensor] | SuperPointNet | None = None,
                 **options: Any) -> None:
        super().__init__(**options)
        if weights is None:
            weights = SHIPPED_WEIGHTS
        if isinstance(weights, SuperPointNet):
            net = weights
        elif isinstance(weights, str) and weights == "random":
            net = random_superpoint()
        else:
            state = check_state_dict(weights, "superpoint weights") if isinstance(weights, Mapping) \
                else load_superpoint_state(weights)
            net = SuperPointNet()
            net.load_state_dict(state)
        self.device = resolve_device("superpoint", self.options.device)
        # channels-last lets oneDNN pick faster convolution kernels (≈1.4× on CPU at 640×480), same numbers
        self.net = net.to(self.device).eval().to(memory_format=torch.channels_last)

    @torch.inference_mode()
    def _extract_same_size(self, images: list[np.ndarray]) -> list[Features]:
        h, w = images[0].shape
        batch = pad_to_cell(self._batch(images)).contiguous(memory_format=torch.channels_last)
        logits, descriptor_maps = self.net(batch)
        heatmap = cell_heatmap(logits, CELL)[..., :h, :w]
        o = self.options
        peaks = detect_peaks(heatmap, nms_radius=o.nms_radius, threshold=o.detection_threshold, border=o.border,
                             top_k=o.top_k, subpixel=o.subpixel)
        out = []
        for (xy, scores), dmap in zip(peaks, descriptor_maps):
            desc = sample_descriptors(dmap, xy, CELL)
            out.append(Features(xy.cpu().numpy().astype(np.float32), scores.cpu().numpy().astype(np.float32),
                                desc.cpu().numpy().astype(np.float32), False, (w, h)))
        return out
