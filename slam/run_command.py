"""`slam run BAG --frontend clear-ir`: preprocess, extract, track, map and close loops over a RealSense recording.

Into --out: trajectory.tum (every tracked frame), keyframes.tum, report.json / report.md (frames, keyframes, tracked
share, initialisation frame or DNI, loops, latency per stage) and, with ground truth (--gt, or in the bag), ATE and
RPE. --rrd FILE records the run for the rerun viewer. Ctrl-C stops reading and writes everything computed so far.
The work itself is slam.pipeline.run_recording, shared with `slam bench`.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from datasets.info_command import add_topic_flags
from slam.frontends import FRONTENDS, frontend_scales
from slam.pipeline import FEATURES, VOCABULARY_DIR, RunOptions, run_recording

__all__ = ["FEATURES", "VOCABULARY_DIR", "configure", "options_from", "run"]  # FEATURES, VOCABULARY_DIR: re-exported


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="ROS1 .bag file or ROS2 bag folder")
    p.add_argument("--frontend", default="clear-ir", choices=list(FRONTENDS),
                   help="preprocessing; IR frontends track IR1, rgb/clahe/retinex/zero-dce the colour stream in grey")
    p.add_argument("--features", default="orb", choices=FEATURES, help="keypoint extractor")
    p.add_argument("--mode", default="mono", choices=["mono", "rgbd"], help="rgbd uses the depth aligned to IR1")
    p.add_argument("--gt", type=Path, default=None, help="ground-truth TUM file (default: ground truth in the bag)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: runs/BAGNAME_FRONTEND)")
    p.add_argument("--rrd", type=Path, default=None, help="write a rerun recording here")
    p.add_argument("--no-loop", action="store_true", help="disable loop closure")
    p.add_argument("--no-depth-odometry", action="store_true",
                   help="rgbd: pose every frame from the features alone, not by ICP on the depth first")
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="stop after N frames")
    p.add_argument("--resize", type=float, default=None, metavar="S",
                   help="scale images by S before everything (default: the frontend's own, "
                        f"{frontend_scales()})")
    p.add_argument("--weights", type=Path, default=None, help="denoiser weights (default: the shipped file)")
    p.add_argument("--feature-weights", type=Path, default=None, help="extractor weights (superpoint)")
    p.add_argument("--vocabulary", type=Path, default=None, help="place-recognition vocabulary (.npz)")
    p.add_argument("--top-k", type=int, default=1000, help="keypoints per frame")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    add_topic_flags(p)


def options_from(args: argparse.Namespace) -> RunOptions:
    return RunOptions(frontend=args.frontend, features=args.features, mode=args.mode, gt=args.gt, rrd=args.rrd,
                      loop_closure=not args.no_loop,
                      depth_odometry=not args.no_depth_odometry, max_frames=args.max_frames, resize=args.resize,
                      weights=args.weights, feature_weights=args.feature_weights, vocabulary=args.vocabulary,
                      top_k=args.top_k, threads=args.threads, ir_topic=args.ir_topic, depth_topic=args.depth_topic,
                      color_topic=args.color_topic)


def run(args: argparse.Namespace) -> int:
    options = options_from(args)
    out: Path = args.out or Path("runs") / f"{args.bag.stem}_{args.frontend}"
    report = run_recording(args.bag, out, options)
    print(report.headline())
    print(f"outputs in {out}/ (trajectory.tum, keyframes.tum, report.md, report.json)"
          + (f"; rerun recording {args.rrd}" if args.rrd else ""))
    return 130 if report.interrupted else 0
