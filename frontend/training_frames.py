"""Frames for the joint SuperPoint stage, taken from training recordings in the views the tracker will be fed.

Every n-th emitter-on IR1 frame of each recording, as raw IR, as the shipped denoiser's output, and (simulator
outputs only, whose truth/ folder holds it) as the clean target. Reserved test scenes are refused, so the learned
detector never sees what `slam eval-features` and `slam bench` score it on.
"""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from datasets.errors import InputError
from datasets.training_inputs import check_training_scene, resolve_input

VIEWS = ("raw-ir", "clear-ir", "clean")


def _truth_folder(recording: Path) -> Path | None:
    folder = (recording if recording.is_dir() else recording.parent) / "truth"
    return folder if (folder / "markers.jsonl").is_file() else None


def recording_frames(paths: Sequence[Path], views: Sequence[str] = VIEWS, every: int = 10, scale: float = 1.0,
                     progress: bool = True) -> tuple[list[str], list[np.ndarray]]:
    """(names, grey uint8 images): one image per kept frame and view, named RECORDING/INDEX/VIEW.

    `scale` resizes every image (INTER_AREA), so labelling and training can run at a lower resolution than the
    sensor's. The clean view is skipped, with a note, for recordings without simulator truth (real bags).
    """
    from datasets.bag_reader import open_recording
    from datasets.sim.truth import TruthReader
    from denoise.registry import make_denoiser

    unknown = [v for v in views if v not in VIEWS]
    if unknown or not views:
        raise InputError(f"--views {' '.join(unknown) or '(none)'}: choose from {', '.join(VIEWS)}")
    if every < 1 or not 0 < scale <= 1:
        raise InputError("--every must be >= 1 and --scale in (0, 1]")
    items = [resolve_input(Path(p)) for p in paths]
    for item in items:
        check_training_scene(item)
    denoiser = make_denoiser("clear-ir") if "clear-ir" in views else None
    names: list[str] = []
    images: list[np.ndarray] = []

    def keep(name: str, image: np.ndarray) -> None:
        if scale != 1:
            image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        names.append(name)
        images.append(image)

    for item in tqdm(items, desc="training frames", unit="recording", disable=not progress, file=sys.stderr):
        truth_folder = _truth_folder(item.recording) if "clean" in views else None
        if "clean" in views and truth_folder is None:
            print(f"note: {item.recording}: no simulator truth, so no clean view from it", file=sys.stderr)
        truth = TruthReader(truth_folder) if truth_folder is not None else None
        with open_recording(item.recording) as rec:
            kept = 0
            for i, frame in enumerate(rec.frames(depth=False, color=False, ir2=False)):
                if i % every or frame.emitter_on is False:
                    continue
                kept += 1
                stem = f"{item.name}/{frame.index:06d}"
                if "raw-ir" in views:
                    keep(f"{stem}/raw-ir", frame.ir)
                if denoiser is not None:
                    keep(f"{stem}/clear-ir", denoiser(frame.ir))
                if truth is not None:
                    keep(f"{stem}/clean", truth.clean(frame.index, frame.ir.shape))
            if kept == 0:
                raise InputError(f"{item.recording}: no emitter-on IR1 frames to train on")
    return names, images
