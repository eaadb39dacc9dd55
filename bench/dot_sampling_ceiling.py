"""The ceiling of a denoiser that sees the scene only where the projector's dots land, on rendered sequences.

Each frame's clean target is kept only at the pixels the projector lights (the simulator's dot mask) and the gaps
are filled by normalised convolution (denoise.fill): `gauss` a plain Gaussian fill, `depth` the same inside depth
layers, so the fill does not bleed across depth edges. `K` frames: the samples of the frame and the K - 1 before it,
moved into the frame by the depth and the ground-truth poses and z-tested against its depth. The result feeds the
SLAM in place of the preprocessing (the bench's oracle path) and bench.frame_match_truth's counts. Scoring only: the
dot mask and the clean target exist only in the simulator.

    python -m bench.dot_sampling_ceiling SEQ_DIR [SEQ_DIR ...] --out DIR [--variants gauss:1 depth:1 depth:5]
"""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import cv2
import numpy as np

from datasets.bag_reader import open_recording
from datasets.camera import Camera
from datasets.sim.truth import TruthReader
from denoise.fill import depth_fill, gauss_fill
from denoise.fusion import splat

FILL_SIGMA = 3.5  # px at 640×480: half the dot spacing
Z_TEST = 0.05  # a moved sample is kept where it lands within this share of the frame's own depth


def moved_samples(camera: Camera, depth_j: np.ndarray, mask_j: np.ndarray, clean_j: np.ndarray,
                  depth_t: np.ndarray, T_t_j: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame j's dot samples moved into frame t: (value sums, counts, depth sums) images of frame t."""
    rows, cols = np.nonzero(mask_j & (depth_j > 0))
    points = camera.backproject(np.stack([cols, rows], 1).astype(np.float64), depth_j[rows, cols])
    return splat(points @ T_t_j[:3, :3].T + T_t_j[:3, 3], clean_j[rows, cols].astype(np.float64), camera, depth_t,
                 Z_TEST)


def sampled_frames(seq: Path, fill: str, frames_used: int):
    """(frame index, filled uint8 image) of every frame of a `slam sim` folder."""
    truth = TruthReader(seq / "truth")
    with open_recording(seq / "seq.bag") as rec:
        camera, gt = rec.rig.ir1, rec.ground_truth
        history: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        for f in rec.frames(depth=True, color=False, ir2=False):
            ft = truth[f.index]
            depth = f.depth.astype(np.float64) / 1000.0
            pose = gt.poses[int(np.argmin(np.abs(gt.t - f.t)))]
            history = [(depth, ft.dot_mask, ft.clean, pose), *history][:frames_used]
            values, counts, depths = (np.zeros(depth.shape) for _ in range(3))
            for depth_j, mask_j, clean_j, pose_j in history:
                v, c, d = moved_samples(camera, depth_j, mask_j, clean_j, depth, np.linalg.inv(pose) @ pose_j)
                values, counts, depths = values + v, counts + c, depths + d
            counts32 = counts.astype(np.float32)
            if fill == "gauss":
                image = gauss_fill(values.astype(np.float32), counts32, FILL_SIGMA)
            else:
                image = depth_fill(values.astype(np.float32), counts32, depth.astype(np.float32),
                                   (depths / np.maximum(counts, 1)).astype(np.float32), FILL_SIGMA)
            yield f.index, np.clip(np.round(image), 0, 255).astype(np.uint8)


def write_variant(seq: Path, out: Path, fill: str, frames_used: int) -> Path:
    """A copy of the sequence folder whose truth's clean images are the filled samples (the bag linked, not copied),
    so the bench's oracle path and bench.frame_match_truth read it as they read the simulator's."""
    out.mkdir(parents=True, exist_ok=True)
    for name in ("seq.bag", "groundtruth.tum"):
        if not (out / name).exists():
            (out / name).symlink_to((seq / name).resolve())
    (out / "truth" / "clean").mkdir(parents=True, exist_ok=True)
    for sub in ("dots", "ir_off"):
        if not (out / "truth" / sub).exists():
            (out / "truth" / sub).symlink_to((seq / "truth" / sub).resolve())
    shutil.copy(seq / "truth" / "markers.jsonl", out / "truth" / "markers.jsonl")
    for index, image in sampled_frames(seq, fill, frames_used):
        cv2.imwrite(str(out / "truth" / "clean" / f"{index:06d}.png"), image)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequences", nargs="+", type=Path, help="slam sim output folders")
    p.add_argument("--out", type=Path, required=True, help="folder of the variants' sequence copies and results")
    p.add_argument("--variants", nargs="+", default=["gauss:1", "depth:1", "depth:5", "depth:10"],
                   metavar="FILL:K", help="fill (gauss, depth) and frames fused")
    p.add_argument("--slam", action="store_true", help="also run monocular SLAM on every variant (oracle path)")
    args = p.parse_args()
    results = []
    for seq in args.sequences:
        for variant in args.variants:
            fill, k = variant.split(":")
            folder = write_variant(seq, args.out / f"{fill}-{k}" / seq.name, fill, int(k))
            row = {"sequence": seq.name, "variant": f"{fill}-{k}", "folder": str(folder)}
            if args.slam:
                from slam.pipeline import RunOptions, run_recording

                report = run_recording(folder / "seq.bag", folder / "run", RunOptions(frontend="raw-ir", threads=1),
                                       leave_progress=False, oracle_truth=folder / "truth")
                row.update(report_summary(report))
            print(json.dumps(row), flush=True)
            results.append(row)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")


def report_summary(report) -> dict:
    """The figures of a run the ceiling table shows: ATE (Sim(3)), its share of path and of a standing estimate's,
    the tracked share, and DNI / held still."""
    a = report.accuracy
    row = {"tracked": round(report.tracked_share, 3), "dni": report.dni}
    if a is not None:
        row.update(ate_m=round(a.ate_rmse, 4), path_share=round(a.ate_rmse / a.path_length, 4),
                   still_share=round(a.ate_rmse / a.still_rmse, 3), held_still=a.held_still)
    return row


if __name__ == "__main__":
    main()
