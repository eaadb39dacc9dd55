"""`slam eval-denoise`: every preprocessing method scored on the reserved test scenes at well-lit, LL and ELL, and on
the real office frames; report.md, results.json and contact sheets into --out.

Evaluation set (denoise.eval_set): rendered (a few poses per test scene along its FB and SQ1 paths, seeded, the
same poses at every lighting) or read from `slam sim` output folders (--sim). Per method × lighting: PSNR and SSIM
against the clean target, raw and after a least-squares gain/offset fit; the dot residual; ArUco markers decoded;
and latency per 640×480 frame (report.md and the contact sheets: denoise.eval_report). Colour-stream methods
(clahe, retinex, zero-dce, llformer, cidnet) enhance the colour frame, which is warped into IR1 through depth to be
scored in the same pixels as the IR methods: every method is scored on the pixels both cameras see. See denoise.evaluation for the metrics and denoise.realir for the real frames.
Methods that fuse frames with depth are fed the frames before each scored one (--history; denoise.eval_history).
"""
from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from datasets.atomic import atomic_write_bytes, atomic_write_text
from datasets.errors import InputError
from datasets.pairs import warp_color_to_ir1
from denoise.base import Denoiser, TorchDenoiser
from denoise.eval_history import DEFAULT_DECIMATE, DEFAULT_HISTORY, HistoryClock, fed_call, fed_output
from denoise.eval_report import FLAT, LATENCY_SIZE, contact_sheet, render_markdown, sheet_tile
from denoise.eval_set import (LIGHTS, EvalFrame, add_scene_options, check_common_options, rendered_source,
                              sim_folder_source)
from denoise.evaluation import (ImageScores, Latency, MarkerCounts, count_markers, detect_markers, dot_residual,
                                fit_gain_offset, make_marker_detector, measure_latency, psnr, score_image, ssim)
from denoise.onnx_runtime import BACKENDS, OnnxModel
from denoise.runtimes import CompiledModel, OpenVINOModel, SelfCalibratingInt8
from denoise.registry import make_denoiser
from denoise.weights import MODELS, default_weights_path
from slam.cli import name_file_pairs, option_words
from viz.report_format import json_safe

METHODS = ("raw", "clahe", "retinex", "ir-classical", "ir-fusion", "unet", "clear-ir", "clear-ir-fusion",
           "clear-ir-fast", "zero-dce", "llformer", "cidnet")
QUICK_FRAMES, QUICK_ROUNDS = 1, 3
REPO = Path(__file__).resolve().parents[1]


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="output folder (report.md, results.json, sheets)")
    p.add_argument("--sim", nargs="+", type=Path, default=None, metavar="DIR",
                   help="score `slam sim` output folders (bag + truth/) instead of rendering the evaluation set")
    add_scene_options(p)
    p.add_argument("--frames", type=int, default=4, metavar="N",
                   help="poses per scene × lighting (rendered) or frames per --sim folder")
    p.add_argument("--seed", type=int, default=0, help="device (dot pattern), noise and pose seed")
    p.add_argument("--methods", nargs="+", default=list(METHODS), metavar="NAME",
                   help=f"methods to score (default: all: {', '.join(METHODS)})")
    p.add_argument("--weights", nargs="+", default=[], metavar="NAME=FILE",
                   help="weights of a learned method (default: the shipped file; methods without one are skipped)")
    p.add_argument("--backend", default="auto", choices=BACKENDS,
                   help="learned models: onnxruntime on the CPU where installed (auto), OpenVINO, eager torch or "
                        "torch.compile (docs/denoiser-speed.md)")
    p.add_argument("--threads", type=int, default=2, help="CPU threads (torch, onnxruntime, OpenCV), the same for all")
    p.add_argument("--rounds", type=int, default=10, help="timed latency rounds per method (after 2 warm-up calls)")
    p.add_argument("--realir", type=Path, default=REPO.parent / "shared" / "realir",
                   help="folder of the real office IR frames (default: <repo>/../shared/realir; skipped if missing)")
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK_FRAMES} pose per scene × lighting and {QUICK_ROUNDS} latency rounds (about a minute)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="render at this fraction of 640×480 (tests; latency is always timed at 640×480)")
    p.add_argument("--history", type=int, default=DEFAULT_HISTORY, metavar="N",
                   help="feed the methods that fuse frames with depth (ir-fusion, clear-ir-fusion) the N frames "
                        "before each scored one, with their stereo depth, as `slam run` does; one-frame methods "
                        "score the frame alone either way; 0: every method sees still frames (default "
                        f"{DEFAULT_HISTORY}: ir-fusion's own history)")
    p.add_argument("--history-decimate", type=int, default=DEFAULT_DECIMATE, metavar="K",
                   help="rendered history: every K-th frame of the 30 fps path before the pose (default "
                        f"{DEFAULT_DECIMATE}: {30 / DEFAULT_DECIMATE:g} fps, the quick bench's rate); --sim folders "
                        "use their own frames")


# ---------------------------------------------------------------------------------------------- the methods
def parse_weights(items: list[str]) -> dict[str, Path]:
    return {name: Path(path) for _, name, path in
            name_file_pairs(items, "--weights", list(MODELS), "clear-ir=runs/clear-ir/weights.pt")}


def build_methods(names: list[str], weights: dict[str, Path], backend: str) -> tuple[dict[str, Denoiser],
                                                                                     dict[str, str], dict[str, str]]:
    """(methods by name, skipped method -> reason, learned method -> weights file used)."""
    unknown = [n for n in names if n not in METHODS]
    if unknown:
        raise InputError(f"--methods: unknown {', '.join(unknown)}; choose from {', '.join(METHODS)}")
    not_chosen = sorted(set(weights) - set(names))
    if not_chosen:
        raise InputError(f"--weights given for {', '.join(not_chosen)}, which --methods leaves out")
    methods, skipped, used = {}, {}, {}
    for name in dict.fromkeys(names):
        if name in MODELS:
            path = weights.get(name, default_weights_path(name))
            if name not in weights and not path.is_file():
                skipped[name] = (f"no weights file at {path} (train with `slam train-denoiser --model {name}`, "
                                 f"or pass --weights {name}=FILE)")
                continue
            methods[name] = make_denoiser(name, path, backend=backend)
            used[name] = str(path)
        else:
            methods[name] = make_denoiser(name)
    return methods, skipped, used


def backend_of(method: Denoiser) -> str:
    if not isinstance(method, TorchDenoiser):
        return "numpy/OpenCV"
    return {OnnxModel: "onnxruntime", SelfCalibratingInt8: "onnxruntime int8", OpenVINOModel: "openvino",
            CompiledModel: "torch.compile"}.get(
        type(method.model), "torch (eager)")


def output_in_ir1(method: Denoiser, frame: EvalFrame, rig, clock: HistoryClock | None = None) -> np.ndarray | None:
    """The method's output in IR1's pixels (colour-stream outputs warped through depth); None without colour. A
    depth-using method is fed the frame's views (the frames before it, then itself, with depth) where it has them;
    every other method, and every method without views, sees the frame on its own."""
    if method.uses_depth and frame.views:
        return fed_output(method, frame.views, rig, clock)
    method.reset()
    if method.input_stream != "color":
        return method(frame.ir)
    if frame.color is None:
        return None
    warped, _ = warp_color_to_ir1(method(frame.color), frame.depth_mm, rig)
    return warped


# --------------------------------------------------------------------------------------------- aggregation
@dataclass
class Cell:
    """Everything scored for one method at one lighting."""

    scores: list[ImageScores] = field(default_factory=list)
    markers: MarkerCounts = field(default_factory=MarkerCounts)

    def summary(self) -> dict:
        out: dict = {"frames": len(self.scores)}
        for key in ImageScores.__dataclass_fields__:
            values = np.array([getattr(s, key) for s in self.scores], float)
            finite = values[~np.isnan(values)]
            out[key] = float(np.mean(finite)) if finite.size else float("nan")
        out["markers"] = asdict(self.markers)
        return out


# ------------------------------------------------------------------------------------------------ real frames
def evaluate_real(folder: Path, methods: dict[str, Denoiser]) -> tuple[dict, bytes | None]:
    """Dot residual and fitted PSNR/SSIM of every method against the emitter-off frame, per emitter-on frame."""
    from denoise.realir import EMITTER_OFF, load_real_pairs

    if not (folder / EMITTER_OFF).is_file():
        reason = f"{folder} has no {EMITTER_OFF}" if folder.is_dir() else f"{folder} does not exist"
        print(f"real frames skipped: {reason}", file=sys.stderr)
        return {"folder": str(folder), "skipped": reason}, None
    pairs = load_real_pairs(folder)
    results, rows = {}, []
    for pair in tqdm(pairs, desc="real frames", unit="frame", disable=None, file=sys.stderr):
        per_method = {}
        row = [sheet_tile(pair.emitter_on, f"input {pair.name.removeprefix('office_ir_')}"),
               sheet_tile(pair.emitter_off, "emitter off (reference)")]
        for name, method in methods.items():
            method.reset()  # each real frame on its own, as output_in_ir1 scores the rendered ones
            out = method(pair.emitter_on)
            residual = dot_residual(out, pair.emitter_off, pair.dot_mask, pair.valid)
            fitted = fit_gain_offset(out, pair.emitter_off, pair.valid)
            per_method[name] = {"dot_residual": residual.on_dots, "dot_residual_off": residual.off_dots,
                                "psnr_fitted": psnr(fitted, pair.emitter_off, pair.valid),
                                "ssim_fitted": ssim(fitted, pair.emitter_off, pair.valid)}
            row.append(sheet_tile(out, name))
        results[pair.name] = {"alignment_ncc": pair.alignment_ncc, "valid_share": float(pair.valid.mean()),
                              "dot_pixels": int(pair.dot_mask.sum()), "methods": per_method}
        rows.append(row)
    return {"folder": str(folder), "frames": results}, contact_sheet(rows)


# ------------------------------------------------------------------------------------------------------- run
def _check(args: argparse.Namespace) -> None:
    check_common_options(args)
    if args.rounds < 1:
        raise InputError(f"--rounds must be >= 1, got {args.rounds}")
    if args.history < 0:
        raise InputError(f"--history must be >= 0, got {args.history}")
    if args.history_decimate < 1:
        raise InputError(f"--history-decimate must be >= 1, got {args.history_decimate}")
    for folder in args.sim or []:
        if not folder.is_dir():
            raise InputError(f"--sim {folder}: no such folder")


def run(args: argparse.Namespace) -> int:
    _check(args)
    if args.quick:
        args.frames, args.rounds = QUICK_FRAMES, QUICK_ROUNDS
    torch.set_num_threads(args.threads)  # before the learned models are built: onnxruntime takes the same count
    cv2.setNumThreads(args.threads)  # and the OpenCV methods
    methods, skipped, used = build_methods(args.methods, parse_weights(args.weights), args.backend)
    for name, why in skipped.items():
        print(f"skipped {name}: {why}", file=sys.stderr)
    history = args.history if any(m.uses_depth for m in methods.values()) else 0  # nobody else reads it
    source = (sim_folder_source(args.sim, args.frames, history) if args.sim else
              rendered_source(args.scenes, args.lights, args.frames, args.seed, args.scale, history,
                              args.history_decimate))
    names = [*methods, FLAT]
    cells: dict[str, dict[str, Cell]] = {n: {} for n in names}
    per_scene: dict[str, dict[str, Cell]] = {n: {} for n in names}
    detector = make_marker_detector()
    sheet_rows, first_frame = {}, None
    bar = tqdm(total=source.count * (1 + history), desc="eval-denoise", unit="frame", disable=None, file=sys.stderr)
    for frame in source.frames:
        bar.update(max(len(frame.views), 1))  # a scored frame and the history rendered for it
        if first_frame is None:
            first_frame = frame
        mask = (warp_color_to_ir1(frame.color, frame.depth_mm, source.rig)[1] if frame.color is not None
                else np.ones(frame.clean.shape, bool))
        outputs = {name: output_in_ir1(m, frame, source.rig, source.clock) for name, m in methods.items()}
        outputs[FLAT] = np.full(frame.clean.shape, float(frame.clean[mask].mean()))
        for name, out in outputs.items():
            if out is None:
                continue
            scores = score_image(out, frame.clean, frame.dot_mask, mask, frame.clean_nir)
            counts = count_markers(detect_markers(np.clip(out, 0, 255).astype(np.uint8), detector), frame.markers,
                                   frame.markers_ignored)
            for target in (cells[name].setdefault(frame.light, Cell()),
                           per_scene[name].setdefault(f"{frame.scene} {frame.light}", Cell())):
                target.scores.append(scores)
                target.markers = target.markers + counts
        if frame.light not in sheet_rows:
            sheet_rows[frame.light] = [sheet_tile(frame.ir, f"IR1 {frame.scene} {frame.light}"),
                                       sheet_tile(frame.clean, "clean target")]
            sheet_rows[frame.light] += [sheet_tile(out, n) for n, out in outputs.items()
                                        if out is not None and n != FLAT]
    bar.close()
    if first_frame is None:
        raise InputError("no emitter-on frames with depth to score in the --sim folders")
    lights = [light for light in LIGHTS if any(light in cells[n] for n in names)]
    if history:
        print(f"history: {source.clock.render_s:.1f} s producing the frames before the scored ones; feeding them: "
              + ", ".join(f"{n} {s:.1f} s" for n, s in source.clock.feed_s.items()), file=sys.stderr)

    latency = measure_latency_at_640(methods, first_frame, args.rounds, source.rig)
    real, real_sheet = evaluate_real(args.realir, methods)

    result = {
        "command": command_line(args),
        "machine": f"{platform.machine()} {platform.system()}, torch {torch.__version__}, {_ort_version()}",
        "threads": args.threads,
        "methods": {n: {"input_stream": m.input_stream, "weights": used.get(n), "backend": backend_of(m)}
                    for n, m in methods.items()},
        "skipped": skipped,
        "sim": {"source": source.label, "scenes": source.scenes, "lights": lights,
                "frames_per_condition": args.frames,
                "history": {"frames": history, "every": None if args.sim else args.history_decimate,
                            "produce_s": source.clock.render_s, "feed_s": source.clock.feed_s},
                "fit": "least-squares gain + offset per image over the scored pixels, clipped to 0-255",
                "results": {n: {light: c.summary() for light, c in v.items()} for n, v in cells.items()},
                "per_scene": {n: {k: c.summary() for k, c in v.items()} for n, v in per_scene.items()}},
        "latency": {n: asdict(v) for n, v in latency.items()},
        "realir": real,
    }
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(json_safe(result), indent=2) + "\n")
    atomic_write_text(out / "report.md", render_markdown(result))
    atomic_write_bytes(out / "sim_sheet.png", contact_sheet(list(sheet_rows.values())))
    if real_sheet is not None:
        atomic_write_bytes(out / "realir_sheet.png", real_sheet)
    print(f"wrote {out / 'report.md'}, {out / 'results.json'}, {out / 'sim_sheet.png'}"
          + (f", {out / 'realir_sheet.png'}" if real_sheet is not None else ""))
    return 0


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this run, every option spelled out."""
    return shlex.join(["slam", "eval-denoise", *option_words(args)])


def measure_latency_at_640(methods: dict[str, Denoiser], frame: EvalFrame, rounds: int, rig) -> dict[str, Latency]:
    """Latency of every method on one 640×480 frame (the first scored frame, resized if it is another size); with a
    history, a depth-using method is fed it with its depth as a recording's next frame, its fusion included."""
    def at_640(image: np.ndarray) -> np.ndarray:
        same = image.shape[1::-1] == LATENCY_SIZE
        return image if same else cv2.resize(image, LATENCY_SIZE, interpolation=cv2.INTER_LINEAR)

    ir = at_640(frame.ir)
    color = at_640(frame.color) if frame.color is not None else np.repeat(ir[..., None], 3, axis=2)
    calls = {name: (fed_call(m, frame.views[-1], rig, LATENCY_SIZE) if m.uses_depth and frame.views else
                    (lambda m=m, x=(color if m.input_stream == "color" else ir): m(x))) for name, m in methods.items()}
    return measure_latency(calls, rounds)


def _ort_version() -> str:
    try:
        import onnxruntime
    except ImportError:
        return "no onnxruntime"
    return f"onnxruntime {onnxruntime.__version__}"
