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
    name: str
    denoiser: str  # a denoise.registry name
    stream: str  # "ir" or "color"


FRONTENDS: dict[str, FrontendChoice] = {c.name: c for c in (
    FrontendChoice("raw-ir", "raw", "ir"),
    FrontendChoice("clear-ir", "clear-ir", "ir"),
    FrontendChoice("unet", "unet", "ir"),
    FrontendChoice("ir-classical", "ir-classical", "ir"),
    FrontendChoice("rgb", "raw", "color"),
    FrontendChoice("clahe", "clahe", "color"),
    FrontendChoice("retinex", "retinex", "color"),
    FrontendChoice("zero-dce", "zero-dce", "color"),
)}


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
