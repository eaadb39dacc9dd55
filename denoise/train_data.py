"""Training data for the denoisers: sequences in, a split by sequence, and datasets of augmented random crops.

A sequence is one recording (a bag, or a simulator output folder). The validation split is made of whole
sequences, so no frame of a validation sequence, nor its neighbour, is ever seen in training. Crops are drawn from
an RNG seeded by (seed, epoch, index): the same sample on every run, every worker and every rank, with no RNG state
to carry across a resume.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from datasets.camera import Rig
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.pairs import pairs_from_frames
from denoise.augment import AugmentConfig, crop_transform, warp_crop, warp_mask
from denoise.exposure import exposure_gain

MIN_VALID_FRACTION = 0.3  # a crop is redrawn (a few times) while less of it has a target
REDRAWS = 5


@dataclass
class Sequence:
    """One recording: its rig and a callable that yields its Frames (called once, when the data is loaded)."""

    name: str
    rig: Rig
    frames: Callable[[], Iterable[Frame]]


@dataclass
class CropSource:
    """One frame's images to crop from: input (H×W grey or H×W×3 RGB uint8) and, for paired training, the target
    (H×W uint8) and its validity mask (H×W bool); `gain` scales the input (the exposure normalisation of its frame)."""

    input: np.ndarray
    target: np.ndarray | None = None
    mask: np.ndarray | None = None
    gain: float = 1.0


def split_by_sequence(names: list[str], val_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """(train names, validation names): a seeded shuffle of whole sequences, at least one on each side."""
    if len(names) < 2:
        raise InputError("training needs at least 2 recordings to hold one out for validation (or pass --val)")
    if len(set(names)) != len(names):
        raise InputError(f"recordings with the same name cannot be told apart in the split: {sorted(names)}")
    order = np.random.default_rng(seed).permutation(sorted(names))
    n_val = min(len(names) - 1, max(1, int(round(val_fraction * len(names)))))
    return sorted(order[n_val:].tolist()), sorted(order[:n_val].tolist())


def _scaled(image: np.ndarray, scale: float) -> np.ndarray:
    if scale == 1.0:
        return image
    h, w = image.shape[:2]
    return cv2.resize(image, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)


def _scaled_mask(mask: np.ndarray, scale: float) -> np.ndarray:
    """A resized pixel has a target only where all it averages had one."""
    return mask if scale == 1.0 else _scaled(mask.astype(np.float32), scale) > 0.999


def load_sources(sequence: Sequence, paired: bool, every: int = 1,
                 exposure_mean: float | None = None, image_scale: float = 1.0) -> list[CropSource]:
    """Crop sources of one sequence: training pairs (IR1 input, warped colour target, mask) when `paired`, else
    the colour frames alone (the zero-reference training of Zero-DCE). `exposure_mean`: the model's input
    normalisation, whose gain is taken over each whole frame (denoise.exposure). `image_scale`: every image
    area-resized by it first, as `slam run` resizes the frames it feeds the frontend (slam.frontends)."""
    if paired:
        pairs = [(_scaled(p.ir, image_scale), _scaled(p.target, image_scale), _scaled_mask(p.mask, image_scale))
                 for p in pairs_from_frames(sequence.frames(), sequence.rig, every)]
        sources = [CropSource(ir, target, mask, exposure_gain(ir, exposure_mean)) for ir, target, mask in pairs]
    else:
        colour = [f.color for f in sequence.frames() if f.color is not None]
        sources = [CropSource(_scaled(c, image_scale)) for c in colour[::every]]
    if not sources:
        what = "emitter-on frames with depth and colour" if paired else "colour frames"
        raise InputError(f"{sequence.name}: no usable {what} for training")
    return sources


class CropDataset(Dataset):
    """`crops_per_frame` crops of every source per epoch; augmented when `augment` is given, else plain crops at
    fixed positions (validation). Items: {"input": (C,h,w), "target": (1,h,w), "mask": (1,h,w)} float32 in [0, 1];
    sources without a target give zero target and mask."""

    def __init__(self, sources: list[CropSource], crop: int, seed: int, augment: AugmentConfig | None,
                 crops_per_frame: int = 1):
        self.sources = sources
        self.crop = crop
        self.seed = seed
        self.augment = augment
        self.crops_per_frame = crops_per_frame
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.sources) * self.crops_per_frame

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        source = self.sources[index // self.crops_per_frame]
        # validation crops do not move with the epoch
        rng = np.random.default_rng([self.seed, self.epoch if self.augment else 0, index])
        for _ in range(REDRAWS):
            affine, gain = crop_transform(rng, source.input.shape[:2], self.crop, self.augment)
            mask = (warp_mask(source.mask, affine, self.crop) if source.mask is not None
                    else np.zeros((self.crop, self.crop), bool))
            if source.mask is None or mask.mean() >= MIN_VALID_FRACTION:
                break
        image = warp_crop(source.input, affine, self.crop).astype(np.float32) / 255.0
        image = image[None] if image.ndim == 2 else image.transpose(2, 0, 1)
        target = (warp_crop(source.target, affine, self.crop).astype(np.float32)[None] / 255.0
                  if source.target is not None else np.zeros((1, self.crop, self.crop), np.float32))
        return {
            "input": torch.from_numpy(np.clip(image * (gain * source.gain), 0.0, 1.0)),
            "target": torch.from_numpy(np.clip(target * gain, 0.0, 1.0)),
            "mask": torch.from_numpy(mask[None].astype(np.float32)),
        }
