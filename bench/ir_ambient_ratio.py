"""The ambient ratio (denoise/ambient.py) of the reserved rooms' rendered set per lighting: the cue on which
`clear-ir-fusion` hands lit frames to the paper's network (docs/denoiser-dark.md). Run:
    python -m bench.ir_ambient_ratio [--frames 4] [--scale 1.0] [--real ../shared/realir]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from datasets.sim.scenes import TEST_SCENES
from denoise.ambient import ambient_ratio
from denoise.eval_set import LIGHTS, rendered_source
from denoise.realir import load_real_pairs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=4, help="poses per room and lighting")
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--real", type=Path, default=None, help="a realir folder: its lit emitter-on frames too")
    args = p.parse_args()
    ratios: dict[str, list[float]] = {light: [] for light in LIGHTS}
    for frame in rendered_source(list(TEST_SCENES), list(LIGHTS), args.frames, 0, args.scale).frames:
        ratios[frame.light].append(ambient_ratio(frame.ir))
    print("| lighting | frames | ambient ratio, min / median / max |\n| --- | --- | --- |")
    for light, values in ratios.items():
        print(f"| {light} | {len(values)} | {min(values):.3f} / {np.median(values):.3f} / {max(values):.3f} |")
    if args.real is not None:
        for pair in load_real_pairs(args.real):
            on = pair.emitter_on if args.scale == 1.0 else cv2.resize(pair.emitter_on, None, fx=args.scale,
                                                                     fy=args.scale, interpolation=cv2.INTER_AREA)
            print(f"| real, lit: {pair.name} | 1 | {ambient_ratio(on):.3f} |")


if __name__ == "__main__":
    main()
