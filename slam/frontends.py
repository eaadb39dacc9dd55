"""The `--frontend` choices of `slam run`: which stream feeds the tracker and which preprocessing cleans it.

IR frontends read IR1 (the depth reference); RGB frontends read the colour stream turned grey, in the colour camera.
Nothing here may use simulator-only information: the same code runs on real D455 bags.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.camera import Camera, Rig
from datasets.errors import InputError
from datasets.frame import Frame


@dataclass(frozen=True)
class FrontendChoice:
    """`scale`: the image scale the frontend runs at unless --resize says otherwise. The learned IR denoisers get
    IR1 at half size (320×240): area-averaging merges the projector's dots, the network then leaves less dot-shaped
    residue for the detector, and it runs ~4× faster (measured in docs/benchmarks.md, `slam bench --quick`).
    `flow_window`: the monocular optical flow's Lucas-Kanade window (SlamConfig.flow_window, px at the flow's
    scale). The denoisers' smooth output needs the wide one to follow its keypoints (CLEAR-IR on quick-bench SQ1
    ELL: 73 of 110 followed points correct with 21 px, 43 of 81 with 11); sharp frames (raw, colour, the clean
    target) follow as well in 11 px, at 0.6-0.7 of the tracker's time (docs/tracker-speed.md)."""

    name: str
    denoiser: str  # a denoise.registry name
    stream: str  # "ir" or "color"
    scale: float = 1.0
    flow_window: int = 11


FRONTENDS: dict[str, FrontendChoice] = {c.name: c for c in (
    FrontendChoice("raw-ir", "raw", "ir"),
    FrontendChoice("clear-ir", "clear-ir", "ir", scale=0.5, flow_window=21),
    FrontendChoice("clear-ir-fusion", "clear-ir-fusion", "ir", scale=0.5, flow_window=21),  # on ir-fusion's image
    FrontendChoice("clear-ir-fast", "clear-ir-fast", "ir", scale=0.5, flow_window=21),  # distilled (denoise.distil)
    FrontendChoice("unet", "unet", "ir", scale=0.5, flow_window=21),
    FrontendChoice("ir-classical", "ir-classical", "ir", flow_window=21),
    FrontendChoice("ir-fusion", "ir-fusion", "ir", scale=0.5, flow_window=21),
    FrontendChoice("rgb", "raw", "color"),
    FrontendChoice("clahe", "clahe", "color"),
    FrontendChoice("retinex", "retinex", "color"),
    FrontendChoice("zero-dce", "zero-dce", "color"),
    FrontendChoice("llformer", "llformer", "color"),
    FrontendChoice("cidnet", "cidnet", "color"),
)}


def frontend_scales() -> str:
    """The frontends' default image scales in words, for --help and bench headers."""
    scaled = [c for c in FRONTENDS.values() if c.scale != 1.0]
    return ", ".join(f"x{c.scale:g} for {c.name}" for c in scaled) + ", x1 otherwise" if scaled else "x1"


def camera_for(choice: FrontendChoice, rig: Rig, bag: str) -> tuple[Camera, np.ndarray]:
    """The tracked camera and T_ir1_cam (identity for IR1), so ground truth of IR1 can be moved onto it."""
    if choice.stream == "ir":
        return rig.ir1, np.eye(4)
    if rig.color is None:
        raise InputError(f"{bag}: --frontend {choice.name} needs a colour stream and the recording has none")
    return rig.color, rig.T_ir1_color


def frame_image(choice: FrontendChoice, frame: Frame) -> np.ndarray | None:
    """The raw image this frontend consumes (None when the frame lacks that stream)."""
    return frame.ir if choice.stream == "ir" else frame.color
