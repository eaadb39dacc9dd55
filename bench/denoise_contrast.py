"""How much of the scene's contrast each denoiser keeps on the reserved test scenes: the output's standard deviation
over the clean target's, on the pixels with a target (a flat-grey answer scores 0, the target 1), median over the
poses of `slam eval-denoise`'s rendered set, the depth-using methods fed each pose's history as there. Run:
    python -m bench.denoise_contrast [--scale 0.5] [--history N] [--weights NAME=FILE ...] [--methods ...]
"""
from __future__ import annotations

import argparse

import numpy as np

from datasets.sim.scenes import TEST_SCENES
from denoise.eval_command import build_methods, output_in_ir1, parse_weights
from denoise.eval_history import DEFAULT_DECIMATE, DEFAULT_HISTORY
from denoise.eval_set import LIGHTS, rendered_source


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", nargs="+", default=["raw", "ir-classical", "unet", "clear-ir"])
    p.add_argument("--weights", nargs="+", default=[], metavar="NAME=FILE")
    p.add_argument("--scale", type=float, default=0.5)
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--history", type=int, default=DEFAULT_HISTORY, metavar="N", help="as `slam eval-denoise`'s")
    p.add_argument("--history-decimate", type=int, default=DEFAULT_DECIMATE, metavar="K")
    p.add_argument("--label", nargs="+", default=[], metavar="NAME=LABEL", help="row names, e.g. clear-ir=prior")
    args = p.parse_args()
    methods, _, _ = build_methods(args.methods, parse_weights(args.weights), "auto")
    labels = dict(item.split("=", 1) for item in args.label)
    history = args.history if any(m.uses_depth for m in methods.values()) else 0
    source = rendered_source(list(TEST_SCENES), list(LIGHTS), args.frames, 0, args.scale, history,
                             args.history_decimate)
    ratios: dict[tuple[str, str], list[float]] = {}
    for frame in source.frames:
        valid = frame.clean > 0
        reference = float(frame.clean[valid].std())
        for name, method in methods.items():
            out = output_in_ir1(method, frame, source.rig)
            if out is not None:
                ratios.setdefault((name, frame.light), []).append(float(out[valid].std()) / max(reference, 1e-6))
    print("| method | " + " | ".join(LIGHTS) + " |")
    print("|---|" + "---|" * len(LIGHTS))
    for name in methods:
        cells = [f"{np.median(ratios[(name, light)]):.2f}" if (name, light) in ratios else "-" for light in LIGHTS]
        print(f"| {labels.get(name, name)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
