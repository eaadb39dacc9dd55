"""Simulator-only denoising targets, for the issue's third lever: a target the dark input can predict.

In the dark the dots' brightness is NIR albedo times the projector's light, and the visible albedo under them is
not observable at 850 nm (docs/denoiser-dark.md, "What the dark input holds"), so a loss against the grey colour
frame rewards a flat hedge. The simulator renders the scene as IR1 would see it under even NIR light
(datasets.sim.render, SimFrame.clean_nir). Targets:
- "colour": the paired colour frame warped into IR1 (datasets.pairs), the paper's target and the default;
- "nir": the NIR image itself;
- "nir-tone": the NIR image's structure at the clean grey target's local brightness (both from the truth folder).
Only training reads these: a real recording has no truth folder, and `slam run` never opens one.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from datasets.errors import InputError
from datasets.pairs import TrainingPair
from datasets.sim.truth import TruthReader

SIM_TARGETS = ("colour", "nir", "nir-tone")
TONE_SIGMA = 1 / 64  # of the image width (10 px at 640): the tone is the clean target's above an object face's scale


def nir_tone(nir: np.ndarray, clean: np.ndarray) -> np.ndarray:
    """NIR structure at the clean target's local brightness: nir · (G∗clean) / (G∗nir), H×W uint8."""
    sigma = TONE_SIGMA * nir.shape[1]
    n = nir.astype(np.float32)
    local_clean = cv2.GaussianBlur(clean.astype(np.float32), (0, 0), sigma)
    local_nir = np.maximum(cv2.GaussianBlur(n, (0, 0), sigma), 1.0)
    return np.clip(np.rint(n * local_clean / local_nir), 0, 255).astype(np.uint8)


def check_sim_target(kind: str, paired_model: bool, paired_words: str, other_targets: bool) -> None:
    """InputError for a --sim-target the model cannot take, or beside flags that choose another target."""
    if kind not in SIM_TARGETS or (kind != "colour" and not paired_model):
        raise InputError(f"--sim-target {kind}: one of {', '.join(SIM_TARGETS)}, for {paired_words} only")
    if kind != "colour" and other_targets:
        raise InputError(f"--sim-target {kind}: replaces the colour-warp target, so it cannot be combined with "
                         "--temporal-weight, --pair-target off or --pair-input dark|both")


def truth_reader(truth_dir: Path | None, source: str, kind: str) -> TruthReader:
    """The truth folder of a simulator recording that holds NIR targets; InputError naming the recording if not."""
    if truth_dir is None or not (truth_dir / "markers.jsonl").is_file():
        raise InputError(f"{source}: --sim-target {kind} needs a simulator output folder (with truth/ beside the bag)")
    reader = TruthReader(truth_dir)
    if not reader.has_nir:
        raise InputError(f"{truth_dir}: no NIR targets (truth/nir/); render it again with this version of `slam sim`")
    return reader


def retarget(pairs: list[TrainingPair], truth: TruthReader, kind: str) -> list[TrainingPair]:
    """The pairs with the simulator's target of `kind` in place of the warped colour (every pixel has one)."""
    if kind == "colour":
        return pairs
    out = []
    for pair in pairs:
        shape = pair.ir.shape[:2]
        nir = truth.nir(pair.index, shape)
        target = nir if kind == "nir" else nir_tone(nir, truth.clean(pair.index, shape))
        out.append(dataclasses.replace(pair, target=target, mask=np.ones(shape, bool)))
    return out
