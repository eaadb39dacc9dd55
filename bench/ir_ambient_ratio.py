"""Whether an IR frame is lit by ambient light or by the projector alone, from the frame itself: the median of its
grey opening (the frame with the dots opened away, what ambient light shows) over the 99th percentile of what the
opening removed (the dots' height). A cue a denoiser could switch on (docs/denoiser-dark.md); on the reserved rooms'
rendered set. Run:
    python -m bench.ir_ambient_ratio [--frames 4] [--scale 1.0]
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np

from datasets.sim.scenes import TEST_SCENES
from denoise.eval_set import LIGHTS, rendered_source


def ambient_ratio(ir: np.ndarray, kernel_px: int = 7) -> float:
    """Median of the grey opening over the 99th percentile of the dots above it (0 in the dark, > 1 when lit)."""
    ir = ir.astype(np.float32)
    opened = cv2.morphologyEx(ir, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel_px,) * 2))
    return float(np.median(opened)) / max(float(np.percentile(ir - opened, 99)), 1.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=4, help="poses per room and lighting")
    p.add_argument("--scale", type=float, default=1.0)
    args = p.parse_args()
    ratios: dict[str, list[float]] = {light: [] for light in LIGHTS}
    for frame in rendered_source(list(TEST_SCENES), list(LIGHTS), args.frames, 0, args.scale).frames:
        ratios[frame.light].append(ambient_ratio(frame.ir, max(3, round(7 * args.scale) | 1)))
    print("| lighting | frames | ambient ratio, min / median / max |\n| --- | --- | --- |")
    for light, values in ratios.items():
        print(f"| {light} | {len(values)} | {min(values):.3f} / {np.median(values):.3f} / {max(values):.3f} |")


if __name__ == "__main__":
    main()
