"""`slam eval-denoise`: every preprocessing method scored on the reserved test scenes at well-lit, LL and ELL, and on
the real office frames; report.md, results.json and contact sheets into --out.

Evaluation set: rendered here (a few poses per test scene along its FB and SQ1 paths, seeded, the same poses at every
lighting) or read from `slam sim` output folders (--sim). Per method × lighting: PSNR and SSIM against the clean
target, raw and after a least-squares gain/offset fit; the dot residual; ArUco markers decoded; and latency per
640×480 frame. Colour-stream methods (clahe, retinex, zero-dce) enhance the colour frame, which is warped into IR1
through depth to be scored in the same pixels as the IR methods: every method is scored on the pixels both cameras
see. See denoise.evaluation for the metrics and denoise.realir for the real frames.
"""
from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import torch
from tqdm import tqdm

from datasets.atomic import atomic_write_bytes, atomic_write_text
from datasets.errors import InputError
from datasets.pairs import warp_color_to_ir1
from denoise.base import Denoiser, TorchDenoiser
from denoise.evaluation import (DOT_RESIDUAL_THRESHOLD, MARKER_CORNER_TOLERANCE_PX, ImageScores, Latency, Marker,
                                MarkerCounts, count_markers, detect_markers, dot_residual, fit_gain_offset,
                                make_marker_detector, measure_latency, psnr, score_image, ssim)
from denoise.onnx_runtime import BACKENDS, OnnxModel
from denoise.registry import make_denoiser
from denoise.weights import MODELS, default_weights_path
from slam.cli import name_file_pairs, option_words
from viz.report_format import fmt, json_safe, table

METHODS = ("raw", "clahe", "retinex", "ir-classical", "unet", "clear-ir", "zero-dce")
LIGHTS = ("well-lit", "ll", "ell")
FLAT = "flat grey"  # reference row: the mean of the target everywhere, what an output unrelated to it fits to
LATENCY_SIZE = (640, 480)
QUICK_FRAMES, QUICK_ROUNDS = 1, 3
TRAJECTORIES = ("fb", "sq1")  # FB ends facing markers on its target; SQ1 sees the room
REPO = Path(__file__).resolve().parents[1]
SHEET_TILE_WIDTH = 320


def configure(p: argparse.ArgumentParser) -> None:
    from datasets.sim.scenes import TEST_SCENES

    p.add_argument("--out", required=True, type=Path, help="output folder (report.md, results.json, sheets)")
    p.add_argument("--sim", nargs="+", type=Path, default=None, metavar="DIR",
                   help="score `slam sim` output folders (bag + truth/) instead of rendering the evaluation set")
    p.add_argument("--scenes", nargs="+", default=list(TEST_SCENES), choices=TEST_SCENES, metavar="SCENE",
                   help=f"reserved test scenes to render (default: all: {', '.join(TEST_SCENES)})")
    p.add_argument("--lights", nargs="+", default=list(LIGHTS), choices=LIGHTS, metavar="LIGHT",
                   help="lighting presets to render (default: well-lit ll ell)")
    p.add_argument("--frames", type=int, default=4, metavar="N",
                   help="poses per scene × lighting (rendered) or frames per --sim folder")
    p.add_argument("--seed", type=int, default=0, help="device (dot pattern), noise and pose seed")
    p.add_argument("--methods", nargs="+", default=list(METHODS), metavar="NAME",
                   help=f"methods to score (default: all: {', '.join(METHODS)})")
    p.add_argument("--weights", nargs="+", default=[], metavar="NAME=FILE",
                   help="weights of a learned method (default: the shipped file; methods without one are skipped)")
    p.add_argument("--backend", default="auto", choices=BACKENDS,
                   help="learned models: onnxruntime on the CPU where installed (auto), or eager torch")
    p.add_argument("--threads", type=int, default=2, help="CPU threads (torch, onnxruntime, OpenCV), the same for all")
    p.add_argument("--rounds", type=int, default=10, help="timed latency rounds per method (after 2 warm-up calls)")
    p.add_argument("--realir", type=Path, default=REPO.parent / "shared" / "realir",
                   help="folder of the real office IR frames (default: <repo>/../shared/realir; skipped if missing)")
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK_FRAMES} pose per scene × lighting and {QUICK_ROUNDS} latency rounds (about a minute)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="render at this fraction of 640×480 (tests; latency is always timed at 640×480)")


# ------------------------------------------------------------------------------------------------- the data
@dataclass
class EvalFrame:
    """One scored capture: IR1 (emitter on), colour, IR1-aligned depth (mm, to warp colour outputs into IR1), and
    the simulator's truth in IR1 pixels (clean target, dot mask, markers in view, and markers_ignored: the others
    inside the image, whose detection counts neither way)."""

    scene: str
    light: str
    index: int
    ir: np.ndarray
    color: np.ndarray | None
    depth_mm: np.ndarray
    clean: np.ndarray
    dot_mask: np.ndarray
    markers: list[Marker]
    markers_ignored: list[Marker] = field(default_factory=list)


@dataclass
class EvalSource:
    """Where the frames come from: a rig and a lazily produced list of frames of known length."""

    label: str
    rig: object
    count: int
    frames: Iterator[EvalFrame]
    scenes: list[str] = field(default_factory=list)


def scene_paths(scene, seed: int) -> tuple[np.random.Generator, list]:
    """The scene's FB and SQ1 paths and an RNG seeded by the scene's own name, to draw evaluation poses from: every
    lighting, and every benchmark, sees the same poses."""
    from datasets.sim.trajectories import make_trajectory

    rng = np.random.default_rng([seed, zlib.crc32(scene.name.encode())])
    return rng, [make_trajectory(s, scene.drive_area.centre, scene.drive_area.half_side, scene.fb_target, seed=seed)
                 for s in TRAJECTORIES]


def _poses(scene, seed: int, n: int) -> list[tuple[int, np.ndarray]]:
    """n (frame seed, T_world_ir1) along the scene's FB and SQ1 paths."""
    rng, paths = scene_paths(scene, seed)
    out = []
    for k in range(n):
        traj = paths[k % len(paths)]
        i = int(rng.integers(len(traj)))
        out.append((1000 * k + i, traj.poses[i]))
    return out


def markers_in_image(scene, camera, T_world_cam: np.ndarray) -> list[Marker]:
    """Every marker of the scene whose four corners project in front of the camera and inside the image."""
    R, origin = T_world_cam[:3, :3], T_world_cam[:3, 3]
    found = []
    for placement in scene.markers:
        local = (placement.corners - origin) @ R
        if np.any(local[:, 2] < 0.05):
            continue
        uv = camera.project(local)
        if uv.min() >= 0 and uv[:, 0].max() <= camera.width - 1 and uv[:, 1].max() <= camera.height - 1:
            found.append((placement.marker_id, uv.astype(np.float32)))
    return found


def rendered_source(scenes: list[str], lights: list[str], frames: int, seed: int, scale: float) -> EvalSource:
    from datasets.sim import Renderer, d455_rig, lighting_preset, make_scene

    sim_rig = d455_rig(scale) if scale != 1.0 else d455_rig()

    def produce() -> Iterator[EvalFrame]:
        for name in scenes:
            scene = make_scene(name)
            poses = _poses(scene, seed, frames)
            for light in lights:
                renderer = Renderer(scene, sim_rig, lighting_preset(light), device_seed=seed)
                for frame_seed, pose in poses:
                    sim = renderer.render(pose, frame_seed)
                    depth = np.clip(np.rint(sim.depth_true / sim_rig.depth_scale), 0, 65535).astype(np.uint16)
                    yield EvalFrame(name, light, frame_seed, sim.ir, sim.color, depth, sim.clean, sim.dot_mask,
                                    list(sim.markers), markers_in_image(scene, sim_rig.ir1, pose))

    label = (f"rendered: {len(scenes)} scene(s) × {len(lights)} lighting(s) × {frames} pose(s), "
             f"{sim_rig.ir1.width}×{sim_rig.ir1.height}, seed {seed}, true depth for the colour warp")
    return EvalSource(label, sim_rig.rig(), len(scenes) * len(lights) * frames, produce(), list(scenes))


def _sim_folder(folder: Path) -> tuple[dict, Path]:
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise InputError(f"--sim {folder}: not a `slam sim` output folder (no meta.json)")
    try:
        meta = json.loads(meta_path.read_text())
        bag = folder / meta["bag"]
        scene, light = meta["scene"], meta["light"]
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise InputError(f"{meta_path}: not a `slam sim` meta.json (needs bag, scene, light)") from None
    if light not in LIGHTS or not isinstance(scene, str):
        raise InputError(f"{meta_path}: unknown lighting {light!r}")
    return meta, bag


def _lit_frames(meta: dict, truth, frames: int) -> list[int]:
    """Up to `frames` evenly spaced emitter-on frame indices (`slam sim --emitter alternating` lights even frames)."""
    lit = [i for i in truth.indices if meta.get("emitter", "on") == "on" or i % 2 == 0]
    if not lit:
        return []
    return sorted({lit[k] for k in np.linspace(0, len(lit) - 1, min(frames, len(lit))).round().astype(int)})


def sim_folder_source(folders: list[Path], frames: int) -> EvalSource:
    from datasets.bag_reader import open_recording
    from datasets.sim.scenes import TEST_SCENES
    from datasets.sim.truth import TruthReader

    metas = [_sim_folder(f) for f in folders]
    wanted = [_lit_frames(meta, TruthReader(f / "truth"), frames) for f, (meta, _) in zip(folders, metas)]
    for folder, (meta, _) in zip(folders, metas):
        if meta["scene"] not in TEST_SCENES:
            print(f"note: {folder} shows {meta['scene']}, not a reserved test scene: learned methods may have "
                  f"trained on it", file=sys.stderr)
    with open_recording(metas[0][1]) as rec:
        rig = rec.rig

    def produce() -> Iterator[EvalFrame]:
        for folder, (meta, bag), indices in zip(folders, metas, wanted):
            truth = TruthReader(folder / "truth")
            with open_recording(bag) as rec:
                for frame in rec.frames(ir2=False):
                    if frame.index not in indices or frame.depth is None:
                        continue
                    t = truth[frame.index]
                    yield EvalFrame(meta["scene"], meta["light"], frame.index, np.asarray(frame.ir), frame.color,
                                    np.asarray(frame.depth), t.clean, t.dot_mask,
                                    [(m.id, m.corners) for m in t.markers])

    label = (f"`slam sim` folders: {', '.join(str(f) for f in folders)}; up to {frames} emitter-on frame(s) each, "
             "stereo depth for the colour warp")
    return EvalSource(label, rig, sum(map(len, wanted)), produce(), sorted({m["scene"] for m, _ in metas}))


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
    return "onnxruntime" if isinstance(method.model, OnnxModel) else "torch (eager)"


def output_in_ir1(method: Denoiser, frame: EvalFrame, rig) -> np.ndarray | None:
    """The method's output in IR1's pixels (colour-stream outputs warped through depth); None without colour. Each
    frame is scored on its own (a multi-frame method sees it with no earlier one)."""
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


# --------------------------------------------------------------------------------------------- contact sheets
def _tile(image: np.ndarray, label: str) -> np.ndarray:
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    size = (SHEET_TILE_WIDTH, round(SHEET_TILE_WIDTH * grey.shape[0] / grey.shape[1]))
    tile = cv2.cvtColor(cv2.resize(np.clip(grey, 0, 255).astype(np.uint8), size, interpolation=cv2.INTER_AREA),
                        cv2.COLOR_GRAY2BGR)
    for colour, width in (((0, 0, 0), 3), ((0, 255, 255), 1)):
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, width, cv2.LINE_AA)
    return tile


def _sheet(rows: list[list[np.ndarray]]) -> bytes:
    width = max(len(r) for r in rows)
    blank = np.zeros_like(rows[0][0])
    image = np.vstack([np.hstack(r + [blank] * (width - len(r))) for r in rows])
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("could not encode the contact sheet")
    return buf.tobytes()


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
        row = [_tile(pair.emitter_on, f"input {pair.name.removeprefix('office_ir_')}"),
               _tile(pair.emitter_off, "emitter off (reference)")]
        for name, method in methods.items():
            method.reset()  # each real frame on its own, as output_in_ir1 scores the rendered ones
            out = method(pair.emitter_on)
            residual = dot_residual(out, pair.emitter_off, pair.dot_mask, pair.valid)
            fitted = fit_gain_offset(out, pair.emitter_off, pair.valid)
            per_method[name] = {"dot_residual": residual.on_dots, "dot_residual_off": residual.off_dots,
                                "psnr_fitted": psnr(fitted, pair.emitter_off, pair.valid),
                                "ssim_fitted": ssim(fitted, pair.emitter_off, pair.valid)}
            row.append(_tile(out, name))
        results[pair.name] = {"alignment_ncc": pair.alignment_ncc, "valid_share": float(pair.valid.mean()),
                              "dot_pixels": int(pair.dot_mask.sum()), "methods": per_method}
        rows.append(row)
    return {"folder": str(folder), "frames": results}, _sheet(rows)


# ------------------------------------------------------------------------------------------------- the report
def render_markdown(result: dict) -> str:
    sim, lights = result["sim"], result["sim"]["lights"]
    names = list(sim["results"])
    cell = sim["results"]
    lines = ["# Denoiser evaluation", "", f"`{result['command']}`", "",
             f"{result['machine']}; {result['threads']} thread(s) for every method.", "", "## Methods", ""]
    lines += table(["method", "input", "weights", "inference"],
                    [[n, m["input_stream"], m["weights"] or "-", m["backend"]] for n, m in result["methods"].items()])
    if result["skipped"]:
        lines += ["", "Skipped:", *(f"- {n}: {why}" for n, why in result["skipped"].items())]
    lines += ["", "## Simulated test scenes", "", f"{sim['source']}. Scenes: {', '.join(sim['scenes'])}.",
              "Every method is scored on the pixels both cameras see (colour-stream outputs are warped into IR1 "
              "through depth); the colour methods enhance the colour stream, the others IR1 (emitter on). "
              f"`{FLAT}` is a reference, not a method: the target's mean everywhere, which is what the least-squares "
              "fit turns any output unrelated to the target into; scores at or below it mean nothing was recovered.",
              ""]
    header = ["method", *lights]

    def rows(fn) -> list[list[str]]:
        return [[n, *(fn(cell[n][light]) if cell[n].get(light, {}).get("frames") else "n/a" for light in lights)]
                for n in names]

    lines += ["### PSNR (dB) / SSIM after a per-image least-squares gain + offset fit", ""]
    lines += table(header, rows(lambda c: f"{fmt(c['psnr_fitted'])} / {fmt(c['ssim_fitted'], 3)}"))
    lines += ["", "### PSNR (dB) / SSIM as output (no fit)", ""]
    lines += table(header, rows(lambda c: f"{fmt(c['psnr'])} / {fmt(c['ssim'], 3)}"))
    lines += ["", "### Dot residual on the dot pixels (and off them)", "",
              "Share of the simulator's dot-mask pixels where the output, brought to the clean target's mean and "
              "contrast, stands out of its 9×9 neighbourhood (white top-hat) by more than the target does plus "
              f"{DOT_RESIDUAL_THRESHOLD:g} grey levels; in brackets the same share over the other pixels (noise "
              "and artefacts that look like dots). 0 = no dot survives.", ""]
    lines += table(header, rows(lambda c: f"{fmt(c['dot_residual'])} ({fmt(c['dot_residual_off'])})"))
    lines += ["", "### ArUco (DICT_4X4_50): correct / missed / false positives, of the markers in view", "",
              f"Correct: the id of a marker in view, every corner within {MARKER_CORNER_TOLERANCE_PX:g} px. Rendered "
              "sets ignore detections of markers inside the image that the simulator does not count as in view "
              "(too small, oblique or partly hidden); with --sim folders those count as false positives.", ""]
    lines += table(header, rows(lambda c: f"{c['markers']['correct']} / {c['markers']['missed']} / "
                                           f"{c['markers']['false_positives']} of {c['markers']['in_view']}"))
    lat = result["latency"]
    lines += ["", f"## Latency per {LATENCY_SIZE[0]}×{LATENCY_SIZE[1]} frame", "",
              f"Wall time in one process, {result['threads']} thread(s), after warm-up, rounds alternating between "
              "methods (a shared machine's load is in these figures).", ""]
    lines += table(["method", "mean ms", "std ms", "median ms", "rounds"],
                    [[n, fmt(v["mean_ms"], 1), fmt(v["std_ms"], 1), fmt(v["median_ms"], 1), str(v["rounds"])]
                     for n, v in lat.items()])
    real = result["realir"]
    lines += ["", f"## Real office frames ({real['folder']})", ""]
    if "skipped" in real:
        lines += [f"Skipped: {real['skipped']}."]
    else:
        lines += ["Each emitter-on viewer screenshot is taken to 640×360 and registered onto the raw emitter-off "
                  "frame (also 640×360) by an affine ECC fit of blurred copies, the text overlay masked out; the dots "
                  "are the dot-sized blobs standing 20 grey levels above the emitter-off frame (so raw scores 1 by "
                  "construction). Residual as above, against the emitter-off frame; PSNR/SSIM after the gain/offset "
                  "fit onto it. All methods take the IR frame here (there is no colour frame of this view). Contact "
                  "sheet: realir_sheet.png.", ""]
        frames = real["frames"]
        lines += table(["method", *(f"{k.removeprefix('office_ir_')} residual, PSNR/SSIM" for k in frames)],
                        [[n, *(f"{fmt(f['methods'][n]['dot_residual'])}, {fmt(f['methods'][n]['psnr_fitted'], 1)}"
                               f"/{fmt(f['methods'][n]['ssim_fitted'], 3)}" for f in frames.values())]
                         for n in next(iter(frames.values()))["methods"]])
        lines += ["", "Registration: " + "; ".join(
            f"{k.removeprefix('office_ir_')}: correlation {fmt(f['alignment_ncc'], 3)}, {f['dot_pixels']} dot "
            f"pixels, {100 * f['valid_share']:.0f}% of the frame scored" for k, f in frames.items()) + "."]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------------- run
def _check(args: argparse.Namespace) -> None:
    if args.frames < 1:
        raise InputError(f"--frames must be >= 1, got {args.frames}")
    if args.rounds < 1:
        raise InputError(f"--rounds must be >= 1, got {args.rounds}")
    if args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    if not 0.1 <= args.scale <= 1.0:
        raise InputError(f"--scale {args.scale}: expected a fraction in [0.1, 1]")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} exists and is not a folder")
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
    source = (sim_folder_source(args.sim, args.frames) if args.sim else
              rendered_source(args.scenes, args.lights, args.frames, args.seed, args.scale))
    names = [*methods, FLAT]
    cells: dict[str, dict[str, Cell]] = {n: {} for n in names}
    per_scene: dict[str, dict[str, Cell]] = {n: {} for n in names}
    detector = make_marker_detector()
    sheet_rows, first_frame = {}, None
    for frame in tqdm(source.frames, total=source.count, desc="eval-denoise", unit="frame", disable=None,
                      file=sys.stderr):
        if first_frame is None:
            first_frame = frame
        mask = (warp_color_to_ir1(frame.color, frame.depth_mm, source.rig)[1] if frame.color is not None
                else np.ones(frame.clean.shape, bool))
        outputs = {name: output_in_ir1(m, frame, source.rig) for name, m in methods.items()}
        outputs[FLAT] = np.full(frame.clean.shape, float(frame.clean[mask].mean()))
        for name, out in outputs.items():
            if out is None:
                continue
            scores = score_image(out, frame.clean, frame.dot_mask, mask)
            counts = count_markers(detect_markers(np.clip(out, 0, 255).astype(np.uint8), detector), frame.markers,
                                   frame.markers_ignored)
            for target in (cells[name].setdefault(frame.light, Cell()),
                           per_scene[name].setdefault(f"{frame.scene} {frame.light}", Cell())):
                target.scores.append(scores)
                target.markers = target.markers + counts
        if frame.light not in sheet_rows:
            sheet_rows[frame.light] = [_tile(frame.ir, f"IR1 {frame.scene} {frame.light}"),
                                       _tile(frame.clean, "clean target")]
            sheet_rows[frame.light] += [_tile(out, n) for n, out in outputs.items() if out is not None and n != FLAT]
    if first_frame is None:
        raise InputError("no emitter-on frames with depth to score in the --sim folders")
    lights = [light for light in LIGHTS if any(light in cells[n] for n in names)]

    latency = measure_latency_at_640(methods, first_frame, args.rounds)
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
    atomic_write_bytes(out / "sim_sheet.png", _sheet(list(sheet_rows.values())))
    if real_sheet is not None:
        atomic_write_bytes(out / "realir_sheet.png", real_sheet)
    print(f"wrote {out / 'report.md'}, {out / 'results.json'}, {out / 'sim_sheet.png'}"
          + (f", {out / 'realir_sheet.png'}" if real_sheet is not None else ""))
    return 0


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this run, every option spelled out."""
    return shlex.join(["slam", "eval-denoise", *option_words(args)])


def measure_latency_at_640(methods: dict[str, Denoiser], frame: EvalFrame, rounds: int) -> dict[str, Latency]:
    """Latency of every method on one 640×480 frame (the first scored frame, resized if it is another size)."""
    def at_640(image: np.ndarray) -> np.ndarray:
        same = image.shape[1::-1] == LATENCY_SIZE
        return image if same else cv2.resize(image, LATENCY_SIZE, interpolation=cv2.INTER_LINEAR)

    ir = at_640(frame.ir)
    color = at_640(frame.color) if frame.color is not None else np.repeat(ir[..., None], 3, axis=2)
    calls = {name: (lambda m=m, x=(color if m.input_stream == "color" else ir): m(x)) for name, m in methods.items()}
    return measure_latency(calls, rounds)


def _ort_version() -> str:
    try:
        import onnxruntime
    except ImportError:
        return "no onnxruntime"
    return f"onnxruntime {onnxruntime.__version__}"
