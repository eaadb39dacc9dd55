"""Frame: one synchronised RealSense capture, the unit that flows from the readers into the pipeline."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Frame:
    """One capture, all images in their native camera; `depth` is aligned to IR1.

    t: float seconds; ir: H×W uint8 (IR1); depth: H×W uint16 millimetres or None; color: H×W×3 uint8 RGB or None;
    emitter_on: from per-frame metadata where the recording has it, else None; index: position in the stream.
    """

    t: float
    ir: np.ndarray
    depth: np.ndarray | None = None
    color: np.ndarray | None = None
    emitter_on: bool | None = None
    index: int = 0
    ir2: np.ndarray | None = None
