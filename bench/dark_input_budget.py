"""What a dark IR frame says about the scene: the dots' peak intensity split into what the aligned depth explains
(the projector's 1/d² falloff), what the visible albedo explains, and the rest (NIR-visible disparity, incidence,
speckle and sensor noise), by least squares on log intensities over the dot peaks of rendered sequences.

    log I = a·log(1/d²) + b·log(albedo) + c, albedo the clean target linearised (gamma 2.2)

Reports R² of depth alone, albedo alone and both (each fitted on its own), per sequence, and the share of the
variance left. Scoring only: the dot mask and the clean target exist only in the simulator.

    python -m bench.dark_input_budget SEQ_DIR [SEQ_DIR ...] [--frames N]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from datasets.bag_reader import open_recording
from datasets.sim.truth import TruthReader


def peak_samples(seq: Path, frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(IR intensity, depth m, linear albedo) at the unsaturated dot peaks with depth of the first `frames` frames."""
    truth = TruthReader(seq / "truth")
    ir_v, depth_v, albedo_v = [], [], []
    with open_recording(seq / "seq.bag") as rec:
        for n, f in enumerate(rec.frames(depth=True, color=False, ir2=False)):
            if n >= frames:
                break
            t = truth[f.index]
            is_max = f.ir == cv2.dilate(f.ir, np.ones((5, 5), np.uint8))
            peaks = is_max & t.dot_mask & (f.depth > 0) & (f.ir > 2) & (f.ir < 250) & (t.clean > 2)
            ir_v.append(f.ir[peaks].astype(np.float64))
            depth_v.append(f.depth[peaks] / 1000.0)
            albedo_v.append((t.clean[peaks] / 255.0) ** 2.2)
    return np.concatenate(ir_v), np.concatenate(depth_v), np.concatenate(albedo_v)


def r_squared(y: np.ndarray, *columns: np.ndarray) -> float:
    x = np.column_stack([*columns, np.ones_like(y)])
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    return 1.0 - float(np.var(y - x @ coef) / np.var(y))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequences", nargs="+", type=Path)
    p.add_argument("--frames", type=int, default=10)
    args = p.parse_args()
    print("| sequence | dot peaks | R² depth (1/d²) | R² albedo | R² both "
          "| left to noise and NIR/visible disparity |")
    print("| --- | --- | --- | --- | --- | --- |")
    for seq in args.sequences:
        ir, depth, albedo = peak_samples(seq, args.frames)
        y, falloff, log_albedo = np.log(ir), np.log(1.0 / depth ** 2), np.log(albedo)
        both = r_squared(y, falloff, log_albedo)
        print(f"| {seq.name} | {len(y)} | {r_squared(y, falloff):.2f} | {r_squared(y, log_albedo):.2f} | "
              f"{both:.2f} | {1 - both:.2f} |")


if __name__ == "__main__":
    main()
