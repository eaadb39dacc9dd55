"""A long recording made of one lap played N times: the stand-in for a 10-minute drive in one room.

Rendering 10 minutes with `slam sim` takes hours here (~2 s a frame), so a memory bench loops a rendered lap that
ends where it starts (SQ1: one square lap): IR1 and depth of every frame, again and again, time running on, with
the lap's ground truth repeated the same way into groundtruth.tum beside the bag. Each lap replays the same images,
so the noise does not change from lap to lap (a real drive's would), and the SLAM sees the room it has mapped: the
case where a map that does not bound itself would grow without need.

    python -m bench.looped_recording SOURCE_BAG OUT.bag --laps 33
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.trajectory import Trajectory, write_tum


def loop_recording(source: Path, out: Path, laps: int) -> int:
    """Write `laps` copies of `source`'s IR1 + depth into `out` (ROS1) and its ground truth beside; frames written."""
    if laps < 1:
        raise InputError(f"--laps {laps}: give at least 1")
    with open_recording(source) as rec:
        frames = [Frame(t=f.t, ir=f.ir, depth=f.depth, emitter_on=f.emitter_on, index=f.index)
                  for f in rec.frames(color=False, ir2=False)]
        gt, rig = rec.ground_truth, rec.rig
    if len(frames) < 2:
        raise InputError(f"{source}: a lap needs at least 2 frames, it has {len(frames)}")
    if gt is None:
        raise InputError(f"{source}: no ground truth (a /ground_truth/pose topic or groundtruth.tum beside it)")
    stamps = np.array([f.t for f in frames])
    period = stamps[-1] - stamps[0] + float(np.median(np.diff(stamps)))  # one lap, the step back to its start included
    fps = 1.0 / float(np.median(np.diff(stamps)))
    n = 0
    with BagWriter(out, rig, fps=fps, streams=("ir", "depth")) as writer:
        for lap in range(laps):
            for f in frames:
                writer.write(Frame(t=f.t + lap * period, ir=f.ir, depth=f.depth, emitter_on=f.emitter_on, index=n))
                n += 1
    write_tum(out.parent / "groundtruth.tum",
              Trajectory(np.concatenate([gt.t + lap * period for lap in range(laps)]),
                         np.concatenate([gt.poses] * laps)))
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="a rendered lap (e.g. a quick-bench SQ1 seq.bag)")
    parser.add_argument("out", type=Path, help="the long .bag to write (groundtruth.tum goes beside it)")
    parser.add_argument("--laps", type=int, default=33, help="copies of the lap (default 33: 10 min of an 18 s lap)")
    args = parser.parse_args()
    try:
        n = loop_recording(args.source, args.out, args.laps)
    except InputError as err:
        raise SystemExit(f"error: {err}") from None
    print(f"{args.out}: {n} frames, {args.laps} laps of {args.source}")


if __name__ == "__main__":
    main()
