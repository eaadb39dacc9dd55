"""Training data for the denoisers: sequences in, a split by sequence, and datasets of augmented random crops.

A sequence is one recording (a bag, or a simulator output folder). The validation split is made of whole
sequences, so no frame of a validation sequence, nor its neighbour, is ever seen in training. Crops are drawn from
an RNG seeded by (seed, epoch, index): the same sample on every run, every worker and every rank, with no RNG state
to carry across a resume. The temporal term (denoise.temporal) trains on consecutive frames instead: a crop of one
frame, the crop of the next that holds where its pixels land, and that landing.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from datasets.camera import Rig
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.onoff_pairs import PairOptions, training_pair_streams
from datasets.pairs import build_pair
from datasets.trajectory import Trajectory
from denoise.augment import AugmentConfig, crop_transform, warp_crop, warp_mask
from denoise.exposure import exposure_gain
from denoise.fusion_prior import fused_images, resized_view
from denoise.sim_targets import retarget, truth_reader
from denoise.temporal import pixel_grid, scene_flow

MIN_VALID_FRACTION = 0.3  # a crop is redrawn (a few times) while less of it has a target
REDRAWS = 5


@dataclass
class Sequence:
    """One recording: its rig and a callable that yields its Frames (called once, when the data is loaded)."""

    name: str
    rig: Rig
    frames: Callable[[], Iterable[Frame]]
    ground_truth: Callable[[], Trajectory | None] = lambda: None  # T_world_cam of IR1, for the temporal term
    source: str = ""  # the recording's path, for errors (default: the name)
    lit_twin: Callable[[], Iterable[Frame]] | None = None  # the same path's frames with the lights on, whose
    # colour is the target of the paired colour models (llformer, cidnet: recipes/colour_pairs_data.sh)
    truth: Path | None = None  # a simulator output's truth/ folder, for --sim-target (denoise.sim_targets)

    def __post_init__(self) -> None:
        self.source = self.source or self.name


@dataclass
class CropSource:
    """One frame's images to crop from: input (H×W grey, H×W×F frames or H×W×3 RGB uint8) and, for paired training,
    the target (H×W uint8) and its validity mask (H×W bool); `gain` scales the input (the exposure normalisation of
    its frame), except its last `fixed_channels` channels (a prior at its own brightness: denoise.fusion_prior)."""

    input: np.ndarray
    target: np.ndarray | None = None
    mask: np.ndarray | None = None
    gain: float = 1.0
    fixed_channels: int = 0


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


def _with_earlier(pairs: list, every: int, input_frames: int) -> list[tuple[np.ndarray, object]]:
    """(IR of every `every`-th pair stacked H×W×input_frames with the pairs' IR before it, newest first; the pair),
    the first pair of the recording standing in for frames before it, as a multi-frame TorchDenoiser does."""
    out = []
    for i in range(0, len(pairs), every):
        earlier = [pairs[max(i - k, 0)].ir for k in range(input_frames)]
        out.append((np.stack(earlier, axis=2), pairs[i]))
    return out


def _fused_sources(streams: list, rig: Rig, every: int, exposure_mean: float | None, image_scale: float,
                   exposure_clip: float | None) -> list[CropSource]:
    """Every `every`-th pair with `ir-fusion`'s image of its frame as a second input channel, the fusion run over
    every pair of the stream in order (denoise.fusion_prior)."""
    sources = []
    for stream in streams:
        views = [resized_view(p.ir, p.depth_m, image_scale) for p in stream]
        fused = fused_images(views, rig.ir1)
        for i in range(0, len(stream), every):
            ir, p = views[i][0], stream[i]
            sources.append(CropSource(np.stack([ir, fused[i]], axis=2), _scaled(p.target, image_scale),
                                      _scaled_mask(p.mask, image_scale),
                                      exposure_gain(ir, exposure_mean, exposure_clip), fixed_channels=1))
    return sources


def load_sources(sequence: Sequence, paired: bool, every: int = 1, exposure_mean: float | None = None,
                 image_scale: float = 1.0, input_frames: int = 1, exposure_clip: float | None = None,
                 pairs: PairOptions = PairOptions(), fused: bool = False,
                 sim_target: str = "colour") -> list[CropSource]:
    """Crop sources of one sequence: training pairs when `paired` (datasets.onoff_pairs: on/off pairs of a recording
    in the emitter on/off mode, else IR1 input, warped colour target, mask), else the colour frames alone (the
    zero-reference training of Zero-DCE). `exposure_mean`: the model's input normalisation, whose gain is taken over
    each whole frame (denoise.exposure; the newest, for several). `image_scale`: every image area-resized by it
    first, as `slam run` resizes the frames it feeds the frontend (slam.frontends). `input_frames` > 1: each input
    is H×W×input_frames, the frame and the usable ones before it (of the same input kind). `fused`: each input is
    H×W×2, the frame and `ir-fusion`'s image of it (the recording's depth needed). `sim_target`: the target kind
    of denoise.sim_targets (a simulator recording's truth folder needed for any but "colour")."""
    if paired:
        streams = training_pair_streams(sequence.frames(), sequence.rig, sequence.source, sequence.name, pairs,
                                        1 if input_frames > 1 or fused else every)
        if sim_target != "colour":
            truth = truth_reader(sequence.truth, sequence.source, sim_target)
            streams = [retarget(stream, truth, sim_target) for stream in streams]
        if fused:
            sources = _fused_sources(streams, sequence.rig, every, exposure_mean, image_scale, exposure_clip)
        elif input_frames > 1:
            sources = [CropSource(ir, _scaled(p.target, image_scale), _scaled_mask(p.mask, image_scale),
                                  exposure_gain(ir[..., 0], exposure_mean, exposure_clip))
                       for stream in streams
                       for ir, p in _with_earlier([dataclasses.replace(p, ir=_scaled(p.ir, image_scale))
                                                   for p in stream], every, input_frames)]
        else:
            scaled = [(_scaled(p.ir, image_scale), _scaled(p.target, image_scale), _scaled_mask(p.mask, image_scale))
                      for stream in streams for p in stream]
            sources = [CropSource(ir, target, mask, exposure_gain(ir, exposure_mean, exposure_clip))
                       for ir, target, mask in scaled]
    else:
        colour = [f.color for f in sequence.frames() if f.color is not None]
        sources = [CropSource(_scaled(c, image_scale)) for c in colour[::every]]
    if not sources:
        what = "emitter-on frames with depth and colour" if paired else "colour frames"
        raise InputError(f"{sequence.name}: no usable {what} for training")
    return sources


TWIN_MATCH_S = 1e-3  # a lit twin's frame is the one stamped within this of the dark frame


def load_colour_pairs(sequence: Sequence, every: int = 1, image_scale: float = 1.0) -> list[CropSource]:
    """Every `every`-th dark colour frame of `sequence` with the lit twin's colour frame of the same time as its
    target (H×W×3 each, the whole frame valid): the pairs LLFormer and CIDNet learn from."""
    if sequence.lit_twin is None:
        raise InputError(f"{sequence.name}: the paired colour models need the lit twin of every recording "
                         "(--lit-twins DIR)")
    lit = {round(f.t / TWIN_MATCH_S): f.color for f in sequence.lit_twin() if f.color is not None}
    dark = [f for f in sequence.frames() if f.color is not None][::every]
    sources = []
    for frame in dark:
        target = lit.get(round(frame.t / TWIN_MATCH_S))
        if target is None:
            continue
        if target.shape != frame.color.shape:
            raise InputError(f"{sequence.name}: its lit twin's colour is {target.shape}, the recording's "
                             f"{frame.color.shape}")
        sources.append(CropSource(_scaled(frame.color, image_scale), _scaled(target, image_scale),
                                  np.ones(_scaled(target, image_scale).shape[:2], bool)))
    if not sources:
        raise InputError(f"{sequence.name}: no colour frame has a lit twin of the same time; was the twin rendered "
                         "from the same scene, path and seed (recipes/colour_pairs_data.sh)?")
    return sources


@dataclass
class TemporalSource:
    """Two consecutive frames and where each pixel of the first lands in the second (H×W×2 pixels, H×W bool)."""

    first: CropSource
    second: CropSource
    landing: np.ndarray
    valid: np.ndarray


POSE_MATCH_S = 1e-3  # a frame's ground-truth pose is the one stamped within this of it


def _pose_at(truth: Trajectory, t: float, name: str) -> np.ndarray:
    i = int(np.argmin(np.abs(truth.t - t)))
    if abs(truth.t[i] - t) > POSE_MATCH_S:
        raise InputError(f"{name}: no ground-truth pose within {POSE_MATCH_S * 1e3:g} ms of the frame at {t:.3f} s")
    return truth.poses[i]


def _scaled_landing(landing: np.ndarray, valid: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The landing of the resized image's pixels: each full-size landing in resized pixels, area-averaged; valid
    where every pixel averaged was."""
    if scale == 1.0:
        return landing, valid
    return _scaled((landing + 0.5) * scale - 0.5, scale), _scaled_mask(valid, scale)


def load_temporal_sources(sequence: Sequence, every: int = 1, exposure_mean: float | None = None,
                          image_scale: float = 1.0, exposure_clip: float | None = None) -> list[TemporalSource]:
    """Every `every`-th usable frame (emitter on, depth, colour) with the usable frame after it, as training pairs
    with the first's landing in the second by its depth and the sequence's ground-truth poses."""
    truth = sequence.ground_truth()
    if truth is None:
        raise InputError(f"{sequence.name}: the temporal term needs ground-truth poses (a /ground_truth/pose topic "
                         "or groundtruth.tum beside the bag)")
    camera = sequence.rig.ir1
    scale_m = sequence.rig.depth_scale
    sources, previous, usable = [], None, 0
    for frame in sequence.frames():
        pair = build_pair(frame, sequence.rig)
        if pair is None:
            continue
        usable += 1
        if previous is not None:
            first_frame, first_pair = previous
            T_next_cam = np.linalg.inv(_pose_at(truth, frame.t, sequence.name)) @ _pose_at(truth, first_frame.t,
                                                                                        sequence.name)
            landing, valid = scene_flow(first_frame.depth * scale_m, frame.depth * scale_m, camera, T_next_cam)
            landing, valid = _scaled_landing(landing, valid, image_scale)
            crops = []
            for p in (first_pair, pair):
                ir = _scaled(p.ir, image_scale)
                crops.append(CropSource(ir, _scaled(p.target, image_scale), _scaled_mask(p.mask, image_scale),
                                        exposure_gain(ir, exposure_mean, exposure_clip)))
            sources.append(TemporalSource(crops[0], crops[1], landing, valid & crops[0].mask))
        previous = (frame, pair) if (usable - 1) % every == 0 else None
    if not sources:
        raise InputError(f"{sequence.name}: no two consecutive emitter-on frames with depth and colour for the "
                         "temporal term")
    return sources


class _SeededCrops(Dataset):
    """`crops_per_frame` crops of every source per epoch, each drawn from an RNG of (seed, epoch, index)."""

    def __init__(self, sources: list, crop: int, seed: int, augment: AugmentConfig | None,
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


class TemporalCropDataset(_SeededCrops):
    """`crops_per_frame` crops of every consecutive pair per epoch: a plain crop of the first frame at a random
    position, the crop of the second centred on where its pixels land, and the landing as a grid_sample grid.
    Only the brightness gain is augmented (one for both frames): a rotation or flip would have to move the landing
    too. Items: CropDataset's keys for the first frame, the same with `_next` for the second, "grid" (h×w×2) and
    "valid" (1×h×w)."""

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        source = self.sources[index // self.crops_per_frame]
        rng = np.random.default_rng([self.seed, self.epoch, index])
        c = self.crop
        h, w = source.first.input.shape[:2]
        if h < c or w < c:
            raise InputError(f"--crop {c}: larger than the {w}×{h} training frames")
        for _ in range(REDRAWS):
            x0, y0 = int(rng.integers(0, w - c + 1)), int(rng.integers(0, h - c + 1))
            valid = source.valid[y0:y0 + c, x0:x0 + c]
            if valid.mean() >= MIN_VALID_FRACTION:
                break
        landing = source.landing[y0:y0 + c, x0:x0 + c]
        centre = np.median(landing[valid], axis=0) if valid.any() else np.array([x0, y0]) + c / 2
        x1 = int(np.clip(np.rint(centre[0] - c / 2), 0, w - c))
        y1 = int(np.clip(np.rint(centre[1] - c / 2), 0, h - c))
        landing = landing - np.array([x1, y1], np.float32)
        valid = valid & np.all((landing >= 0) & (landing <= c - 1), axis=2)
        gain = float(rng.uniform(*self.augment.brightness))
        item = {"grid": torch.from_numpy(pixel_grid(landing, c)),
                "valid": torch.from_numpy(valid[None].astype(np.float32))}
        for suffix, src, x, y in (("", source.first, x0, y0), ("_next", source.second, x1, y1)):
            window = (slice(y, y + c), slice(x, x + c))
            item["input" + suffix] = torch.from_numpy(
                np.clip(src.input[window].astype(np.float32)[None] / 255.0 * (gain * src.gain), 0.0, 1.0))
            item["target" + suffix] = torch.from_numpy(
                np.clip(src.target[window].astype(np.float32)[None] / 255.0 * gain, 0.0, 1.0))
            item["mask" + suffix] = torch.from_numpy(src.mask[window][None].astype(np.float32))
        return item


class CropDataset(_SeededCrops):
    """`crops_per_frame` crops of every source per epoch; augmented when `augment` is given, else plain crops at
    fixed positions (validation). Items: {"input": (C,h,w), "target": (1,h,w), or (3,h,w) for a colour target,
    "mask": (1,h,w)} float32 in [0, 1];
    sources without a target give zero target and mask."""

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
        gains = np.full((len(image), 1, 1), gain * source.gain, np.float32)
        gains[len(image) - source.fixed_channels:] = gain
        target = (warp_crop(source.target, affine, self.crop).astype(np.float32) / 255.0
                  if source.target is not None else np.zeros((self.crop, self.crop), np.float32))
        target = target[None] if target.ndim == 2 else target.transpose(2, 0, 1)
        return {
            "input": torch.from_numpy(np.clip(image * gains, 0.0, 1.0)),
            "target": torch.from_numpy(np.clip(target * gain, 0.0, 1.0)),
            "mask": torch.from_numpy(mask[None].astype(np.float32)),
        }
