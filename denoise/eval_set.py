"""The evaluation set of `slam eval-denoise` (and the benches that score denoisers alike): frames with the
simulator's truth, rendered at a few seeded poses per test scene along its FB and SQ1 paths (the same poses at every
lighting) or read from `slam sim` output folders.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from datasets.errors import InputError
from denoise.eval_history import HistoryClock, View, history_indices
from denoise.evaluation import Marker

LIGHTS = ("well-lit", "ll", "ell")
TRAJECTORIES = ("fb", "sq1")  # FB ends facing markers on its target; SQ1 sees the room


@dataclass
class EvalFrame:
    """One scored capture: IR1 (emitter on), colour, IR1-aligned depth (mm, to warp colour outputs into IR1), and
    the simulator's truth in IR1 pixels (clean target, dot mask, markers in view, and markers_ignored: the others
    inside the image, whose detection counts neither way); pose: T_world_ir1 where rendered (None from a bag);
    views: with a history, the frames that led to it and then itself, as a depth-using method is fed them
    (denoise.eval_history; empty: every method sees the frame alone, with no depth); clean_nir: the NIR target
    (scoring only; None where a folder has none)."""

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
    pose: np.ndarray | None = None
    views: list[View] = field(default_factory=list)
    clean_nir: np.ndarray | None = None


@dataclass
class EvalSource:
    """Where the frames come from: a rig and a lazily produced list of frames of known length; clock: the time its
    history frames took to produce."""

    label: str
    rig: object
    count: int
    frames: Iterator[EvalFrame]
    scenes: list[str] = field(default_factory=list)
    clock: HistoryClock = field(default_factory=HistoryClock)


def add_scene_options(p: argparse.ArgumentParser) -> None:
    """--scenes and --lights of the commands that score on this set."""
    from datasets.sim.scenes import TEST_SCENES

    p.add_argument("--scenes", nargs="+", default=list(TEST_SCENES), choices=TEST_SCENES, metavar="SCENE",
                   help=f"reserved test scenes to render (default: all: {', '.join(TEST_SCENES)})")
    p.add_argument("--lights", nargs="+", default=list(LIGHTS), choices=LIGHTS, metavar="LIGHT",
                   help="lighting presets to render (default: well-lit ll ell)")


def check_common_options(args: argparse.Namespace) -> None:
    """InputError for a bad --frames, --threads, --scale or --out of those commands."""
    if args.frames < 1:
        raise InputError(f"--frames must be >= 1, got {args.frames}")
    if args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    if not 0.1 <= args.scale <= 1.0:
        raise InputError(f"--scale {args.scale}: expected a fraction in [0.1, 1]")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} exists and is not a folder")


def scene_paths(scene, seed: int) -> tuple[np.random.Generator, list]:
    """The scene's FB and SQ1 paths and an RNG seeded by the scene's own name, to draw evaluation poses from: every
    lighting, and every benchmark, sees the same poses."""
    from datasets.sim.trajectories import make_trajectory

    rng = np.random.default_rng([seed, zlib.crc32(scene.name.encode())])
    return rng, [make_trajectory(s, scene.drive_area.centre, scene.drive_area.half_side, scene.fb_target, seed=seed)
                 for s in TRAJECTORIES]


def _frame_seed(k: int, i: int) -> int:
    return 1000 * k + i


def _poses(scene, seed: int, n: int) -> list[tuple[int, int, object]]:
    """n (pose number k, index i on its path, the path: a Trajectory) along the scene's FB and SQ1 paths."""
    rng, paths = scene_paths(scene, seed)
    out = []
    for k in range(n):
        traj = paths[k % len(paths)]
        out.append((k, int(rng.integers(len(traj))), traj))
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


def rendered_source(scenes: list[str], lights: list[str], frames: int, seed: int, scale: float, history: int = 0,
                    every: int = 1) -> EvalSource:
    """With `history`, each frame also carries the up to `history` frames before it on its path, `every` path
    frames (30 fps) apart, each rendered with its own stereo depth, and its own stereo depth."""
    from datasets.sim import Renderer, d455_rig, lighting_preset, make_scene

    sim_rig = d455_rig(scale) if scale != 1.0 else d455_rig()
    clock = HistoryClock()

    def produce() -> Iterator[EvalFrame]:
        for name in scenes:
            scene = make_scene(name)
            poses = _poses(scene, seed, frames)
            for light in lights:
                renderer = Renderer(scene, sim_rig, lighting_preset(light), device_seed=seed)
                for k, i, path in poses:
                    sim = renderer.render(path.poses[i], _frame_seed(k, i))
                    depth = np.clip(np.rint(sim.depth_true / sim_rig.depth_scale), 0, 65535).astype(np.uint16)
                    views = []
                    if history:
                        t0 = time.perf_counter()
                        for j in history_indices(i, history, every):
                            before = renderer.render(path.poses[j], _frame_seed(k, j))
                            views.append(View(before.ir, before.depth, float(path.t[j])))
                        views.append(View(sim.ir, sim.depth, float(path.t[i])))
                        clock.render_s += time.perf_counter() - t0
                    yield EvalFrame(name, light, _frame_seed(k, i), sim.ir, sim.color, depth, sim.clean,
                                    sim.dot_mask, list(sim.markers), markers_in_image(scene, sim_rig.ir1,
                                                                                      path.poses[i]),
                                    path.poses[i], views, sim.clean_nir)

    label = (f"rendered: {len(scenes)} scene(s) × {len(lights)} lighting(s) × {frames} pose(s), "
             f"{sim_rig.ir1.width}×{sim_rig.ir1.height}, seed {seed}, true depth for the colour warp")
    if history:
        label += (f"; depth-using methods fed the {history} frame(s) before each pose on its path at "
                  f"{30.0 / every:g} fps, with stereo depth")
    return EvalSource(label, sim_rig.rig(), len(scenes) * len(lights) * frames, produce(), list(scenes), clock)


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


def sim_folder_source(folders: list[Path], frames: int, history: int = 0) -> EvalSource:
    """With `history`, each frame also carries the up to `history` frames with depth before it in its recording
    (all of them, emitter on or off, as `slam run` reads them; a frame without depth restarts the history)."""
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
    clock = HistoryClock()

    def produce() -> Iterator[EvalFrame]:
        for folder, (meta, bag), indices in zip(folders, metas, wanted):
            truth = TruthReader(folder / "truth")
            before: deque[View] = deque(maxlen=history)
            with open_recording(bag) as rec:
                for frame in rec.frames(ir2=False):
                    if frame.depth is None:
                        before.clear()
                        continue
                    view = View(np.asarray(frame.ir), np.asarray(frame.depth), float(frame.t))
                    if frame.index in indices:
                        t = truth[frame.index]
                        yield EvalFrame(meta["scene"], meta["light"], frame.index, view.ir, frame.color,
                                        view.depth, t.clean, t.dot_mask, [(m.id, m.corners) for m in t.markers],
                                        views=[*before, view] if history else [], clean_nir=t.clean_nir)
                    if history:
                        before.append(view)

    label = (f"`slam sim` folders: {', '.join(str(f) for f in folders)}; up to {frames} emitter-on frame(s) each, "
             "stereo depth for the colour warp")
    if history:
        label += f"; depth-using methods fed the {history} frame(s) with depth before each in its recording"
    return EvalSource(label, rig, sum(map(len, wanted)), produce(), sorted({m["scene"] for m, _ in metas}), clock)
