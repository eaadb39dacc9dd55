"""Training of the learned denoisers, on one process or many under torchrun.

clear-ir and unet learn from pairs (dotted IR1 → colour warped into IR1; on recordings in the emitter on/off mode,
the on frame or its projector-only image → the off frames: datasets.onoff_pairs) with DenoiseLoss, and with
`temporal_weight` from consecutive pairs with denoise.temporal's term added; zero-dce learns from the colour frames
alone with its zero-reference losses; llformer and cidnet from dark colour frames and their lit twins
(denoise.colour_loss). Adam with a per-step cosine decay, early stopping on the
validation loss, a checkpoint after every epoch (model, optimiser, scheduler, epoch, early-stopping state, every
rank's RNG state) that `resume` continues from exactly, a CSV log and a loss-curve PNG. The best weights go to
OUT/MODEL.pt with OUT/MODEL.json beside them (command, seed, sha256, split, configuration).

Scale-out: under `torchrun --nproc_per_node N` (WORLD_SIZE > 1) the model is wrapped in DistributedDataParallel
(gloo on CPU, nccl on GPU) and a DistributedSampler splits the crops; losses are averaged over ranks, so every rank
takes the same early-stopping decision. Reproducible: crops come from RNGs seeded by (seed, epoch, index), the
sampler by (seed, epoch), dropout by seed + rank; the same seed gives bit-identical weights on CPU.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import os
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler
from tqdm import tqdm

from datasets.atomic import atomic_path, atomic_write_text
from datasets.errors import InputError
from datasets.provenance import portable_command, portable_values
from datasets.onoff_pairs import PAIR_INPUTS, PAIR_TARGETS, PairOptions
from denoise.augment import AugmentConfig
from denoise.colour_loss import ColourPairLoss
from denoise.colour_models import COLOUR_PAIRED_MODELS
from denoise.distil import CACHE as TEACHER_CACHE, check_distillation, with_teacher_targets
from denoise.loss import DenoiseLoss, DenoiseLossConfig
from denoise.loss_curve import write_loss_curve
from denoise.sim_targets import check_sim_target
from denoise.temporal import temporal_consistency
from denoise.train_data import (CropDataset, Sequence, TemporalCropDataset, load_colour_pairs, load_sources,
                                load_temporal_sources)
from denoise.train_model import PAIRED_MODELS, PAIRED_WORDS, PRIORS, starting_network
from denoise.weights import MODELS, read_torch_file, save_weights
from denoise.zero_dce import ZeroReferenceLoss

CHECKPOINT = "checkpoint.pt"
LOG = "log.csv"
CURVE = "loss_curve.png"
MIN_IMPROVEMENT = 1e-5  # relative drop of the validation loss that counts as progress


@dataclass
class TrainConfig:
    model: str = "clear-ir"
    out_dir: str = "runs/denoise"
    epochs: int = 50
    batch_size: int = 4
    crop: int = 128
    crops_per_frame: int = 4
    every: int = 1  # use every n-th usable frame of each recording
    lr: float = 1e-3
    min_lr: float = 1e-5
    patience: int = 8  # epochs without validation improvement before stopping
    seed: int = 0
    device: str = "cpu"
    resume: bool = False
    exposure_mean: float | None = 0.35  # clear-ir/unet input normalisation (denoise.exposure); None: off
    image_scale: float = 1.0  # frames area-resized by this first (slam run feeds clear-ir/unet IR1 at 0.5)
    init_weights: str | None = None  # start from these weights (fine-tuning) with a fresh optimiser and schedule
    stop_after: int | None = None  # end this invocation after this many epochs in all (the schedule still spans
    # `epochs`): CPU training in chunks, continued later with resume
    stop_after_minutes: float | None = None  # end this invocation before an epoch that would end later than this
    # many minutes after it began (judged by its slowest epoch); the schedule still spans `epochs`
    temporal_weight: float = 0.0  # clear-ir/unet: weight of denoise.temporal's term (> 0: train on consecutive
    # frames with ground-truth poses; validation stays the plain loss, comparable across runs)
    input_frames: int | None = None  # clear-ir/unet: frames the network sees (UNetConfig.input_frames); None: those
    # of init_weights, else 1. More than init_weights takes: its first convolution widened (weights.with_input_frames)
    prior: str = "none"  # clear-ir: predict a residual on a prior: "classical" (ClearIRConfig.prior) or "fusion"
    # (ClearIRConfig.fused_input), candidates measured in docs/denoiser-dark.md; "none" trains the paper's network
    sim_target: str = "colour"  # clear-ir/unet on simulator output: the target kind (denoise.sim_targets)
    pair_target: str | None = None  # clear-ir/unet on recordings in the emitter on/off mode (datasets.onoff_pairs):
    pair_input: str | None = None  # off|color and dark|lit|both; None: the off frames, both inputs
    teacher: str | None = None  # distil: the targets are this weights file's outputs on the inputs (denoise.distil)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: DenoiseLossConfig = field(default_factory=DenoiseLossConfig)


@dataclass
class TrainResult:
    weights: Path
    sha256: str
    best_epoch: int
    best_val_loss: float
    epochs_run: int


@dataclass
class _Distributed:
    rank: int
    world: int
    device: torch.device
    owns_group: bool = False  # this call started the process group, so it ends it

    @property
    def main(self) -> bool:
        return self.rank == 0


def _init_distributed(device: str) -> _Distributed:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device}: CUDA is not available on this machine")
    if world == 1:
        return _Distributed(0, 1, torch.device(device))
    owns_group = not dist.is_initialized()
    if owns_group:
        dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if device.startswith("cuda"):
        torch.cuda.set_device(local_rank)
        return _Distributed(dist.get_rank(), world, torch.device("cuda", local_rank), owns_group)
    return _Distributed(dist.get_rank(), world, torch.device(device), owns_group)


def _average(ctx: _Distributed, total: float, count: int) -> float:
    """Mean over every rank's samples."""
    t = torch.tensor([total, float(count)], dtype=torch.float64, device=ctx.device)
    if ctx.world > 1:
        dist.all_reduce(t)
    return float(t[0] / t[1].clamp_min(1.0))


class _Objective(nn.Module):
    """The training loss of a batch for one kind of model; a batch of consecutive frames (TemporalCropDataset) adds
    the temporal term to the mean of both frames' losses."""

    def __init__(self, model_name: str, loss_config: DenoiseLossConfig, temporal_weight: float = 0.0,
                 net: nn.Module | None = None):
        super().__init__()
        self.paired = model_name in PAIRED_MODELS or model_name in COLOUR_PAIRED_MODELS
        self.loss = (DenoiseLoss(loss_config) if model_name in PAIRED_MODELS
                     else ColourPairLoss(getattr(net, "hvi", None)) if self.paired else ZeroReferenceLoss())
        self.temporal_weight = temporal_weight

    def forward(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        x = batch["input"]
        if self.paired and "input_next" in batch:
            pred, pred_next = model(torch.cat([x, batch["input_next"]])).chunk(2)
            supervised = 0.5 * (self.loss(pred, batch["target"], batch["mask"])
                                + self.loss(pred_next, batch["target_next"], batch["mask_next"]))
            return supervised + self.temporal_weight * temporal_consistency(
                pred, pred_next, batch["target"], batch["target_next"], batch["mask_next"], batch["grid"],
                batch["valid"])
        if self.paired:
            return self.loss(model(x), batch["target"], batch["mask"])
        enhanced, curves = model(x)
        return self.loss(x, enhanced, curves)


def _rng_state(ctx: _Distributed) -> list:
    """Every rank's torch RNG state (dropout is the only stateful randomness), gathered for the checkpoint."""
    state = {"cpu": torch.get_rng_state()}
    if ctx.device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state(ctx.device)
    if ctx.world == 1:
        return [state]
    gathered = [None] * ctx.world
    dist.all_gather_object(gathered, state)
    return gathered


def _set_rng_state(ctx: _Distributed, states: list) -> None:
    if len(states) != ctx.world:  # a different number of processes: fall back to fresh per-rank seeds
        return
    torch.set_rng_state(states[ctx.rank]["cpu"])
    if ctx.device.type == "cuda" and "cuda" in states[ctx.rank]:
        torch.cuda.set_rng_state(states[ctx.rank]["cuda"], ctx.device)


def _write_log(out: Path, history: list[dict], model_name: str) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["epoch", "train_loss", "val_loss", "lr", "best"])
    writer.writeheader()
    writer.writerows(history)
    atomic_write_text(out / LOG, buffer.getvalue())
    write_loss_curve(out / CURVE, [h["epoch"] for h in history],
                     {"train": [h["train_loss"] for h in history], "val": [h["val_loss"] for h in history]},
                     f"{model_name} loss")


def _check(config: TrainConfig, train_sequences: list[Sequence], val_sequences: list[Sequence]) -> None:
    if config.model not in MODELS:
        raise InputError(f"--model {config.model!r}: choose one of {', '.join(MODELS)}")
    if not train_sequences or not val_sequences:
        raise InputError("training needs at least one training and one validation recording")
    overlap = {s.name for s in train_sequences} & {s.name for s in val_sequences}
    if overlap:
        raise InputError(f"recordings in both the training and the validation split: {sorted(overlap)}")
    if config.crop % 8 or config.crop < 8:
        raise InputError(f"--crop {config.crop}: must be a positive multiple of 8")
    for flag, value in (("--epochs", config.epochs), ("--batch-size", config.batch_size),
                        ("--crops-per-frame", config.crops_per_frame), ("--every", config.every),
                        ("--patience", config.patience), ("--stop-after", config.stop_after or 1)):
        if value < 1:
            raise InputError(f"{flag} {value}: must be at least 1")
    if config.stop_after_minutes is not None and not config.stop_after_minutes > 0:
        raise InputError(f"--stop-after-minutes {config.stop_after_minutes}: must be above 0")
    if not 0 < config.image_scale <= 1:
        raise InputError(f"--image-scale {config.image_scale}: expected a scale in (0, 1]")
    if config.temporal_weight < 0 or (config.temporal_weight > 0 and config.model not in PAIRED_MODELS):
        raise InputError(f"--temporal-weight {config.temporal_weight}: a weight >= 0, for "
                         f"{PAIRED_WORDS} only")
    if config.input_frames is not None and (config.input_frames < 1 or config.model not in PAIRED_MODELS):
        raise InputError(f"--input-frames {config.input_frames}: at least 1, for {PAIRED_WORDS} only")
    if config.prior not in PRIORS:
        raise InputError(f"--prior {config.prior}: one of {', '.join(PRIORS)}")
    if config.prior != "none" and config.model != "clear-ir":
        raise InputError(f"--prior {config.prior}: for clear-ir only (the U-Net is the paper's baseline)")
    check_sim_target(config.sim_target, config.model in PAIRED_MODELS, PAIRED_WORDS,
                     config.temporal_weight > 0 or _pair_options(config).needs_off_frames)
    if config.prior == "fusion" and config.temporal_weight > 0:
        raise InputError("--prior fusion and --temporal-weight cannot be combined yet")
    if (config.input_frames or 1) > 1 and config.temporal_weight > 0:
        raise InputError("--input-frames above 1 and --temporal-weight cannot be combined yet")
    for flag, value, choices in (("--pair-target", config.pair_target, PAIR_TARGETS),
                                 ("--pair-input", config.pair_input, PAIR_INPUTS)):
        if value is not None and (value not in choices or config.model not in PAIRED_MODELS):
            raise InputError(f"{flag} {value}: one of {', '.join(choices)}, for {PAIRED_WORDS} only")
    if _pair_options(config).needs_off_frames and config.temporal_weight > 0:
        raise InputError("--temporal-weight trains on colour-warp pairs: it cannot be combined with --pair-target off "
                         "or --pair-input dark|both yet")
    check_distillation(config)
    checkpoint_path = Path(config.out_dir) / CHECKPOINT
    if checkpoint_path.exists() and not config.resume:
        raise InputError(f"{checkpoint_path}: a training run is already here; pass --resume or choose another --out")
    if config.resume and not checkpoint_path.is_file():
        raise InputError(f"{checkpoint_path}: no checkpoint to resume from")


def _pair_options(config: TrainConfig) -> PairOptions:
    """The pairs the recordings give; with the temporal term, the colour-warp pairs it is trained on, validation
    included."""
    if config.temporal_weight > 0:
        return PairOptions(config.pair_target or "color", config.pair_input or "lit", config.seed)
    return PairOptions(config.pair_target, config.pair_input, config.seed)


def _out_of_time(ctx: _Distributed, config: TrainConfig, began: float, slowest_epoch: float) -> bool:
    """Whether one more epoch would end past config.stop_after_minutes; every rank takes the slowest rank's view."""
    if config.stop_after_minutes is None or slowest_epoch == 0.0:
        return False
    t = torch.tensor([time.monotonic() - began + slowest_epoch], dtype=torch.float64, device=ctx.device)
    if ctx.world > 1:
        dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return float(t) > 60.0 * config.stop_after_minutes


def _batches(ctx: _Distributed, loader: DataLoader, desc: str):
    for batch in tqdm(loader, desc=desc, disable=not ctx.main, leave=False, dynamic_ncols=True):
        yield {k: v.to(ctx.device, non_blocking=True) for k, v in batch.items()}


def train(config: TrainConfig, train_sequences: list[Sequence], val_sequences: list[Sequence],
          command: str | None = None) -> TrainResult | None:
    """Train `config.model` on the crops of `train_sequences`, validating on `val_sequences`. Returns the result
    on the main process (None on the other ranks)."""
    began = time.monotonic()
    _check(config, train_sequences, val_sequences)
    ctx = _init_distributed(config.device)
    out = Path(config.out_dir)
    checkpoint_path = out / CHECKPOINT
    torch.manual_seed(config.seed + ctx.rank)
    if ctx.device.type == "cuda":
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False
    paired = config.model in PAIRED_MODELS
    ckpt = None
    if config.resume:
        ckpt = read_torch_file(checkpoint_path, "checkpoint")
        if not isinstance(ckpt, dict) or ckpt.get("model") != config.model:
            raise InputError(f"{checkpoint_path}: not a checkpoint of a {config.model} run")
    net, frames, prior = starting_network(config, ckpt, checkpoint_path)
    exposure = config.exposure_mean if paired else None
    clip = net.config.exposure_clip if paired else None
    net = net.to(ctx.device)
    pairs = _pair_options(config)

    def crop_sources(sequences: list[Sequence]) -> list:
        if config.model in COLOUR_PAIRED_MODELS:
            return [s for q in sequences for s in load_colour_pairs(q, config.every, config.image_scale)]
        return [s for q in sequences
                for s in load_sources(q, paired, config.every, exposure, config.image_scale, frames, clip, pairs,
                                      fused=prior == "fusion", sim_target=config.sim_target)]

    if config.temporal_weight > 0:
        sources = [s for q in train_sequences
                   for s in load_temporal_sources(q, config.every, exposure, config.image_scale, clip)]
        train_set = TemporalCropDataset(sources, config.crop, config.seed, config.augment, config.crops_per_frame)
        val_sources = crop_sources(val_sequences)
    else:
        train_sources, val_sources = crop_sources(train_sequences), crop_sources(val_sequences)
        if config.teacher:
            train_sources, val_sources = with_teacher_targets(config.teacher, [train_sources, val_sources],
                                                              out / TEACHER_CACHE)
        train_set = CropDataset(train_sources, config.crop, config.seed, config.augment, config.crops_per_frame)
    val_set = CropDataset(val_sources, config.crop, config.seed, None, config.crops_per_frame)
    sampler = DistributedSampler(train_set, ctx.world, ctx.rank, shuffle=True, seed=config.seed, drop_last=True)
    loader = DataLoader(train_set, config.batch_size, sampler=sampler, drop_last=True)
    val_loader = DataLoader(val_set, config.batch_size, sampler=DistributedSampler(val_set, ctx.world, ctx.rank,
                                                                                   shuffle=False))
    if len(loader) == 0:
        raise InputError(f"{len(train_set)} training crops make no batch of {config.batch_size} per process: "
                         "lower --batch-size or raise --crops-per-frame")

    model = DistributedDataParallel(net) if ctx.world > 1 else net
    objective = _Objective(config.model, config.loss, config.temporal_weight, net).to(ctx.device)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=config.epochs * len(loader),
                                                           eta_min=config.min_lr)
    state = {"epoch": 0, "best_val": float("inf"), "best_epoch": 0, "bad_epochs": 0, "history": [], "sha256": ""}
    weights_path = out / f"{config.model}.pt"
    if ckpt is not None:
        net.load_state_dict(ckpt["state_dict"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        state = ckpt["state"]
        _set_rng_state(ctx, ckpt["rng"])

    last_epoch = min(config.epochs, config.stop_after or config.epochs)
    slowest_epoch = 0.0
    while (state["epoch"] < last_epoch and state["bad_epochs"] < config.patience
           and not _out_of_time(ctx, config, began, slowest_epoch)):
        epoch, epoch_began = state["epoch"], time.monotonic()
        train_set.set_epoch(epoch)
        sampler.set_epoch(epoch)
        model.train()
        total, count = 0.0, 0
        for batch in _batches(ctx, loader, f"{config.model} epoch {epoch + 1}/{config.epochs}"):
            loss = objective(model, batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            total += float(loss.detach()) * len(batch["input"])
            count += len(batch["input"])
        train_loss = _average(ctx, total, count)

        model.eval()
        total, count = 0.0, 0
        with torch.no_grad():
            for batch in _batches(ctx, val_loader, "validation"):
                total += float(objective(net, batch)) * len(batch["input"])
                count += len(batch["input"])
        val_loss = _average(ctx, total, count)

        improved = val_loss < state["best_val"] * (1 - MIN_IMPROVEMENT)
        if improved:
            state.update(best_val=val_loss, best_epoch=epoch + 1, bad_epochs=0)
            if ctx.main:
                state["sha256"] = save_weights(weights_path, config.model, net)
        else:
            state["bad_epochs"] += 1
        state["epoch"] = epoch + 1
        state["history"].append({"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss,
                                 "lr": optimizer.param_groups[0]["lr"], "best": int(improved)})
        rng = _rng_state(ctx)
        if ctx.main:
            with atomic_path(checkpoint_path) as tmp:
                torch.save({"model": config.model, "state_dict": net.state_dict(), "optimizer": optimizer.state_dict(),
                            "scheduler": scheduler.state_dict(), "state": state, "rng": rng}, tmp)
            _write_log(out, state["history"], config.model)
            tqdm.write(f"{config.model} epoch {epoch + 1}: train {train_loss:.4f}  val {val_loss:.4f}"
                       + ("  (best)" if improved else ""), file=sys.stderr)
        slowest_epoch = max(slowest_epoch, time.monotonic() - epoch_began)

    result = None
    if ctx.main:
        record = {
            "model": config.model, "weights": weights_path.name, "sha256": state["sha256"], "seed": config.seed,
            "command": portable_command(command if command is not None else shlex.join(sys.argv)),
            "world_size": ctx.world,
            **{f"{k}_sha256": hashlib.sha256(Path(v).read_bytes()).hexdigest() if v else None
               for k, v in (("init_weights", config.init_weights), ("teacher", config.teacher))},
            "best_epoch": state["best_epoch"], "best_val_loss": state["best_val"], "epochs_run": state["epoch"],
            "train_sequences": [s.name for s in train_sequences], "val_sequences": [s.name for s in val_sequences],
            "config": portable_values(dataclasses.asdict(config)), "torch": torch.__version__,
        }
        atomic_write_text(out / f"{config.model}.json", json.dumps(record, indent=2) + "\n")
        result = TrainResult(weights_path, state["sha256"], state["best_epoch"], state["best_val"], state["epoch"])
    if ctx.world > 1:
        dist.barrier()
        if ctx.owns_group:
            dist.destroy_process_group()
    return result
