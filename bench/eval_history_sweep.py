"""How `slam eval-denoise`'s scores of the depth-using methods depend on --history: fitted SSIM and contrast kept
(denoise.evaluation, over every pixel) for each history length, on the same rendered poses (the history rendered
once, at the longest length, and cut for the shorter ones; 0 is the still frame alone, no depth). It chose the
default. Run:
    python -m bench.eval_history_sweep [--scenes ...] [--lights ll ell] [--frames 2] [--lengths 0 1 4 8 16 24]
"""
from __future__ import annotations

import argparse

import numpy as np

from denoise.eval_command import build_methods
from denoise.eval_history import DEFAULT_DECIMATE, fed_output
from denoise.eval_set import rendered_source
from denoise.evaluation import score_image


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", nargs="+", default=["ir-fusion", "clear-ir-fusion"])
    p.add_argument("--scenes", nargs="+", default=["test-office", "test-lab"])
    p.add_argument("--lights", nargs="+", default=["ll", "ell"])
    p.add_argument("--frames", type=int, default=2, help="poses per scene × lighting")
    p.add_argument("--lengths", nargs="+", type=int, default=[0, 1, 4, 8, 16, 24])
    p.add_argument("--scale", type=float, default=0.5)
    args = p.parse_args()
    methods, _, _ = build_methods(args.methods, {}, "auto")
    source = rendered_source(args.scenes, args.lights, args.frames, 0, args.scale, max(args.lengths),
                             DEFAULT_DECIMATE)
    scores: dict[tuple[str, str, int], list[tuple[float, float]]] = {}
    for frame in source.frames:
        for name, method in methods.items():
            for n in args.lengths:
                method.reset()
                out = fed_output(method, frame.views[-(n + 1):], source.rig) if n else method(frame.ir)
                s = score_image(out, frame.clean, frame.dot_mask)
                scores.setdefault((name, frame.light, n), []).append((s.ssim_fitted, s.contrast))
    print("| method | light | " + " | ".join(f"history {n}" for n in args.lengths) + " |")
    print("|---|---|" + "---|" * len(args.lengths))
    for name in methods:
        for light in args.lights:
            cells = [np.mean(scores[(name, light, n)], axis=0) for n in args.lengths]
            print(f"| {name} | {light} | " + " | ".join(f"{s:.3f} / {c:.2f}" for s, c in cells) + " |")


if __name__ == "__main__":
    main()
