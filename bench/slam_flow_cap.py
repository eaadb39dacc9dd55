"""Tracker time and accuracy against the optical flow's cap on followed map points, side by side on one sequence.

The input is what the bench's clean-oracle row tracks: the simulator's clean target of every IR frame of a `slam sim`
folder at 640×480, ORB, monocular with images (the largest tracker time of the quick bench, most of it Lucas-Kanade
on ~700 followed map points). Features are extracted once; one SLAM per cap then takes each frame in turn, so a drift in
the machine's speed (seen here: the same code 1.6× faster one hour than the hour before) hits them alike.
Reports the tracker's own time per tracked frame (mean, median, and the mean's ratio to the first cap's),
Lucas-Kanade's part, the ATE and whether --repeats rounds gave the same trajectory. Run:
    OPENBLAS_NUM_THREADS=1 python -m bench.slam_flow_cap bench/results/slam-bench-quick/sequences/test-office_sq1_ell_seed0
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from datasets.bag_reader import open_recording
from datasets.sim.truth import TruthReader
from frontend.registry import make_extractor
from slam.config import SlamConfig
from slam.evaluation import ate
from slam.pipeline import VOCABULARY_DIR
from slam.system import TRACKER_STAGES, Slam
from slam.vocabulary import Vocabulary


def load(folder: Path):
    """The tracked camera, ground truth and per-frame (t, features, clean image) of a `slam sim` folder."""
    truth = TruthReader(folder / "truth")
    extractor = make_extractor("orb", top_k=1000)
    with open_recording(folder / "seq.bag") as rec:
        camera, gt = rec.rig.ir1, rec.ground_truth
        frames = []
        for frame in rec.frames(depth=False, color=False, ir2=False):
            clean = truth.clean(frame.index, (camera.height, camera.width))
            frames.append((frame.t, extractor.extract(clean), clean))
    return camera, gt, frames


def lockstep(camera, frames, caps: list[int], vocabulary: Vocabulary):
    """One SLAM per cap, fed each frame in turn (the order rotating from frame to frame), so every frame's timings
    are taken moments apart: per cap the tracker's own ms and Lucas-Kanade's per tracked frame, and the trajectory."""
    slams = [Slam(camera, "mono", dataclasses.replace(SlamConfig(), flow_max_points=cap), vocabulary=vocabulary)
             for cap in caps]
    tracker, flow = [[] for _ in caps], [[] for _ in caps]
    for i, (t, features, image) in enumerate(frames):
        for k in np.roll(np.arange(len(caps)), i):
            r = slams[k].process(t, features, None, image)
            if any(s in r.latency_ms for s in TRACKER_STAGES):
                tracker[k].append(sum(r.latency_ms.get(s, 0.0) for s in TRACKER_STAGES))
                flow[k].append(r.latency_ms.get("optical_flow", 0.0))
    for slam in slams:
        slam.finish()
    return [(np.array(tracker[k]), np.array(flow[k]), slams[k].trajectory()) for k in range(len(caps))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path, help="a `slam sim` output folder (seq.bag, truth/)")
    parser.add_argument("--caps", type=int, nargs="+", default=[1_000_000, 450, 300],
                        help="flow_max_points values (1000000: no cap)")
    parser.add_argument("--repeats", type=int, default=2, help="lockstep rounds (the trajectories must agree)")
    args = parser.parse_args()
    camera, gt, frames = load(args.sequence)
    vocabulary = Vocabulary.load(VOCABULARY_DIR / "orb.npz")
    rounds = [lockstep(camera, frames, args.caps, vocabulary) for _ in range(args.repeats)]
    print(f"{args.sequence.name}: {len(frames)} frames, clean target at {camera.width}×{camera.height}, ORB, mono, "
          f"{args.repeats} lockstep rounds")
    print(f"{'cap':>9s} {'tracker ms':>11s} {'median':>7s} {'LK ms':>6s} {'ratio':>6s} {'ATE m':>7s} {'tracked':>8s} same")
    base = None
    for k, cap in enumerate(args.caps):
        runs = [r[k] for r in rounds]
        digests = {hashlib.sha256(tr.poses.tobytes()).hexdigest() for _, _, tr in runs}
        tracker = np.concatenate([r[0] for r in runs])
        base = base if base is not None else tracker.mean()
        traj = runs[0][2]
        print(f"{cap:9d} {tracker.mean():11.2f} {np.median(tracker):7.2f} {np.concatenate([r[1] for r in runs]).mean():6.2f} "
              f"{tracker.mean() / base:6.2f} {ate(gt, traj, 'sim3').stats.rmse:7.4f} {len(traj):4d}/{len(frames):<3d} "
              f"{'yes' if len(digests) == 1 else 'no'}")


if __name__ == "__main__":
    main()
