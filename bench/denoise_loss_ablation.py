"""Loss-weight ablation of CLEAR-IR: each variant trained from scratch on the same data, seed and step budget, then
scored on held-out whole sequences with metrics that do not depend on the loss being ablated.

Variants: the default DenoiseLossConfig; each of the six terms set to 0; equal weights; the perceptual term with each
feature extractor the project has (vgg19-random is the default's). Training goes through `slam train-denoiser`'s own
option parser and configuration (denoise.train_command), so every variant's record holds the exact command that
reproduces it; the recordings are read once and replayed to every variant. Scoring reuses denoise.evaluation: PSNR
and SSIM against the simulator's truth/clean (raw and after the per-image gain/offset fit) and the dot residual, on
evenly spaced emitter-on frames of the validation recordings.

Resumable: a variant whose score.json exists is skipped, one with a checkpoint but no weights record is resumed.

    python -m bench.denoise_loss_ablation            # about 60 minutes on one CPU thread
    python -m bench.denoise_loss_ablation --variants default no-tv --epochs 1   # a subset
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from datasets.atomic import atomic_write_text
from datasets.errors import InputError
from datasets.pairs import warp_color_to_ir1
from datasets.training_inputs import check_training_scene, resolve_input
from denoise import train_command
from denoise.eval_set import EvalFrame, sim_folder_source
from denoise.evaluation import ImageScores, score_image
from denoise.loss import LOSS_TERMS
from denoise.registry import make_denoiser
from denoise.train import train
from denoise.train_data import Sequence
from denoise.weights import default_weights_path
from viz.report_format import fmt, json_safe, table

REPO = Path(__file__).resolve().parents[1]
# Held out: the shipped clear-ir.pt's own validation sequences (denoise/weights/clear-ir.json), so the
# clear-ir-encoder candidate has never seen them either; training uses three other scenes at all three lightings.
VAL_SEQUENCES = ("lab-2_sq1_ell", "office-3_fb_ll", "office-5_sq2_well-lit", "warehouse-1_sq2_well-lit")
TRAIN_SEQUENCES = tuple(f"{scene}_{seq}" for scene in ("lab-1", "office-1", "warehouse-2")
                        for seq in ("fb_ll", "sq1_ell", "sq2_well-lit"))
# variant -> (--loss-weights, --perceptual); None keeps DenoiseLossConfig's defaults
VARIANTS: dict[str, tuple[str | None, str]] = {
    "default": (None, "vgg19-random"),
    **{f"no-{term}": (f"{term}=0", "vgg19-random") for term in LOSS_TERMS},
    "equal": (",".join(f"{term}=1" for term in LOSS_TERMS), "vgg19-random"),
    "perceptual-xfeat": (None, "xfeat"),
    "perceptual-clear-ir-encoder": (None, "clear-ir-encoder"),
}
METRICS = ("psnr_fitted", "ssim_fitted", "psnr", "ssim", "dot_residual", "dot_residual_off")
RAW, SHIPPED = "raw input (reference)", "shipped clear-ir.pt (reference)"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--data", type=Path, default=Path("/work/data/denoise"), help="folder of `slam sim` sequences")
    p.add_argument("--train", nargs="+", default=list(TRAIN_SEQUENCES), metavar="NAME", help="training sequences")
    p.add_argument("--val", nargs="+", default=list(VAL_SEQUENCES), metavar="NAME",
                   help="validation sequences (held out whole; scored and used for the training's validation loss)")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS), metavar="NAME",
                   help=f"variants to run (default: all: {', '.join(VARIANTS)})")
    p.add_argument("--runs", type=Path, default=Path("/work/runs/loss-ablation"), help="training outputs")
    p.add_argument("--results", type=Path, default=REPO / "bench" / "results" / "denoise-loss-ablation",
                   help="results.md and results.json")
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--every", type=int, default=3, help="use every n-th usable frame")
    p.add_argument("--crop", type=int, default=96)
    p.add_argument("--crops-per-frame", type=int, default=3)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--frames", type=int, default=4, help="scored emitter-on frames per validation sequence")
    return p.parse_args(argv)


def train_argv(args: argparse.Namespace, variant: str, resume: bool) -> list[str]:
    """The `slam train-denoiser` arguments of one variant."""
    weights, extractor = VARIANTS[variant]
    argv = [*(str(args.data / n) for n in args.train), "--val", *(str(args.data / n) for n in args.val),
            "--model", "clear-ir", "--out", str(args.runs / variant), "--epochs", str(args.epochs),
            "--every", str(args.every), "--crop", str(args.crop), "--crops-per-frame", str(args.crops_per_frame),
            "--batch-size", str(args.batch_size), "--lr", str(args.lr), "--seed", str(args.seed),
            "--patience", str(args.epochs), "--threads", str(args.threads), "--exposure-mean", "0.35",
            "--perceptual", extractor]
    if weights is not None:
        argv += ["--loss-weights", weights]
    return argv + (["--resume"] if resume else [])


def cached_sequence(folder: Path) -> Sequence:
    """A recording read once (IR2 dropped) and replayed to every variant."""
    from datasets.bag_reader import open_recording

    item = resolve_input(folder)
    check_training_scene(item)  # refuses the reserved test scenes
    with open_recording(item.recording) as recording:
        frames = [dataclasses.replace(f, ir2=None) for f in recording.frames(ir2=False)]
        rig = recording.rig
    return Sequence(item.name, rig, lambda: iter(frames))


def score(denoise, frames: list[EvalFrame], rig) -> dict:
    """Mean of every metric over all frames and per lighting."""
    per_light: dict[str, list[ImageScores]] = {}
    for frame in frames:
        mask = warp_color_to_ir1(frame.color, frame.depth_mm, rig)[1]
        per_light.setdefault(frame.light, []).append(score_image(denoise(frame), frame.clean, frame.dot_mask, mask))

    def mean(scores: list[ImageScores]) -> dict:
        return {m: float(np.nanmean([getattr(s, m) for s in scores])) for m in METRICS} | {"frames": len(scores)}

    return {"all": mean([s for v in per_light.values() for s in v]), **{k: mean(v) for k, v in per_light.items()}}


def run_variant(args: argparse.Namespace, variant: str, sequences: dict[str, Sequence], frames: list[EvalFrame],
                rig) -> dict:
    out = args.runs / variant
    resume = (out / "checkpoint.pt").is_file() and not (out / "clear-ir.json").is_file()
    parser = argparse.ArgumentParser()
    train_command.configure(parser)
    targs = parser.parse_args(train_argv(args, variant, resume))
    config = train_command.training_config(targs)
    command = train_command.command_line(targs)
    start = time.perf_counter()
    if not (out / "clear-ir.json").is_file():
        train(config, [sequences[n] for n in args.train], [sequences[n] for n in args.val], command)
    train_s = time.perf_counter() - start
    record = json.loads((out / "clear-ir.json").read_text())
    steps = _steps(out)
    model = make_denoiser("clear-ir", out / "clear-ir.pt", backend="torch")
    start = time.perf_counter()
    scores = score(lambda f: model(f.ir), frames, rig)
    return {"variant": variant, "loss": dataclasses.asdict(config.loss), "command": command.removesuffix(" --resume"),
            "train_wall_s": train_s, "score_wall_s": time.perf_counter() - start, "steps": steps,
            "best_epoch": record["best_epoch"], "epochs_run": record["epochs_run"], "sha256": record["sha256"],
            "scores": scores}


def _steps(out: Path) -> int:
    """Optimiser steps taken, from the checkpoint's scheduler (it steps once per batch)."""
    return int(torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=True)["scheduler"]["last_epoch"])


def render_markdown(result: dict) -> str:
    lines = ["# CLEAR-IR loss-weight ablation", "",
             f"Training: {', '.join(result['train'])}. Validation (held out whole, scored): "
             f"{', '.join(result['val'])}; {result['frames_per_sequence']} emitter-on frames each, 640×480. "
             f"{result['machine']}, {result['threads']} thread(s). Every variant: same data, seed and step budget; "
             "the command is in results.json.", "",
             "PSNR/SSIM against the simulator's truth/clean after the per-image gain/offset fit (fitted) and as "
             "output; dot residual = share of dot pixels still standing out (lower is better; in brackets the same "
             "test off the dots).", ""]
    header = ["variant", "PSNR fitted", "SSIM fitted", "PSNR", "SSIM", "dot residual (off)", "ELL SSIM fitted",
              "steps", "train min"]
    rows = []
    for name, v in result["variants"].items():
        s = v["scores"]["all"]
        ell = v["scores"].get("ell", {}).get("ssim_fitted", float("nan"))
        rows.append([name, fmt(s["psnr_fitted"], 2), fmt(s["ssim_fitted"], 4), fmt(s["psnr"], 2), fmt(s["ssim"], 4),
                     f"{fmt(s['dot_residual'], 4)} ({fmt(s['dot_residual_off'], 4)})", fmt(ell, 4),
                     str(v.get("steps", "-")), fmt(v["train_wall_s"] / 60, 1) if "train_wall_s" in v else "-"])
    lines += table(header, rows)
    return "\n".join(lines) + "\n"


def write_results(args: argparse.Namespace, result: dict) -> None:
    args.results.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.results / "results.json", json.dumps(json_safe(result), indent=2) + "\n")
    atomic_write_text(args.results / "results.md", render_markdown(result))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)  # the colour warp of the training pairs and the scoring
    overlap = set(args.train) & set(args.val)
    if overlap:
        raise InputError(f"--train and --val share {sorted(overlap)}")
    names = [*args.train, *args.val]
    sequences = {n: cached_sequence(args.data / n) for n in tqdm(names, desc="reading recordings", file=sys.stderr)}
    source = sim_folder_source([args.data / n for n in args.val], args.frames)
    frames = list(source.frames)
    result = {"train": args.train, "val": args.val, "frames_per_sequence": args.frames, "threads": args.threads,
              "machine": f"{platform.machine()} {platform.system()}, torch {torch.__version__}",
              "command": "python -m bench.denoise_loss_ablation " + " ".join(argv if argv is not None else sys.argv[1:]),
              "variants": {}}
    shipped = make_denoiser("clear-ir", default_weights_path("clear-ir"), backend="torch")
    result["variants"][RAW] = {"scores": score(lambda f: f.ir, frames, source.rig)}
    result["variants"][SHIPPED] = {"scores": score(lambda f: shipped(f.ir), frames, source.rig)}
    for variant in args.variants:
        done = args.runs / variant / "score.json"
        if not done.is_file():
            tqdm.write(f"variant {variant}", file=sys.stderr)
            atomic_write_text(done, json.dumps(json_safe(run_variant(args, variant, sequences, frames, source.rig)),
                                               indent=2) + "\n")
        result["variants"][variant] = json.loads(done.read_text())
        write_results(args, result)
    write_results(args, result)
    print(f"wrote {args.results / 'results.md'}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
