"""Depth odometry's bias on a render: ICP between consecutive frames, started at the true step (docs/robustness.md).

python -m bench.icp_step_bias SEQ FIRST LAST [--scale 0.5] [--start true|zero] [--no-prior] [--no-free]
                              [--iterations 4 4 3]

SEQ is a `slam sim` folder (seq.bag and groundtruth.tum). Prints the mean, median and rms of the estimated step
minus the true one in the camera frame (mm; x right, y down, z forward), over all frames and split by how many
directions ICP left free. A mean that grows with the step and flips with its sign is a bias of the alignment itself,
not of the motion model or the features.
"""
import argparse
from pathlib import Path

import cv2
import numpy as np

from datasets.bag_reader import open_recording
from datasets.trajectory import read_tum
from slam.depth_odometry import DepthOdometryOptions, align, depth_pyramid
from slam.geometry import invert


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequence", type=Path)
    p.add_argument("first", type=int)
    p.add_argument("last", type=int)
    p.add_argument("--scale", type=float, default=0.5, help="image scale of the depth (default: 0.5, CLEAR-IR's)")
    p.add_argument("--start", choices=["true", "zero"], default="true", help="ICP's guess: the true step or none")
    p.add_argument("--no-prior", action="store_true", help="no prior on the guess's translation at the coarse levels")
    p.add_argument("--no-free", action="store_true", help="step along every direction (min_constraint 0)")
    p.add_argument("--iterations", type=int, nargs=3, default=list(DepthOdometryOptions.iterations))
    args = p.parse_args()
    options = DepthOdometryOptions(iterations=tuple(args.iterations),
                                   guess_accel=0.0 if args.no_prior else DepthOdometryOptions.guess_accel,
                                   min_constraint=0.0 if args.no_free else DepthOdometryOptions.min_constraint)
    truth = read_tum(args.sequence / "groundtruth.tum")
    errors, free = [], []
    with open_recording(args.sequence / "seq.bag") as recording:
        camera = recording.rig.ir1.scaled(args.scale)
        previous = None
        for frame in recording.frames(color=False, ir2=False):
            if frame.index < args.first:
                continue
            if frame.index >= args.last or frame.depth is None:
                break
            depth = cv2.resize(frame.depth, (camera.width, camera.height), interpolation=cv2.INTER_NEAREST)
            pyramid = depth_pyramid(depth.astype(np.float32) * 0.001, camera.K, options)
            T = truth.poses[np.argmin(np.abs(truth.t - frame.t))]
            if previous is not None:
                step = invert(previous[1]) @ T
                result = align(previous[0], pyramid, step if args.start == "true" else np.eye(4), options,
                               frame.t - previous[2])
                errors.append((result.T_ref_cur[:3, 3] - step[:3, 3]) * 1e3)
                free.append(result.free.shape[1])
            previous = (pyramid, T, frame.t)
    E, F = np.array(errors), np.array(free)
    fmt = lambda v: np.array2string(np.asarray(v), precision=2, suppress_small=True)
    print(f"{args.sequence.name}, frames {args.first}-{args.last}, {len(E)} steps, start {args.start}: mean "
          f"{fmt(E.mean(0))} mm, median {fmt(np.median(E, 0))}, rms {fmt(np.sqrt((E ** 2).mean(0)))}")
    for k in sorted(set(F.tolist())):
        print(f"  {k} free: {np.sum(F == k)} steps, mean {fmt(E[F == k].mean(0))} mm")


if __name__ == "__main__":
    main()
