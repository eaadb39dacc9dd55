"""Tracker time and accuracy of SlamConfig variants, side by side on one rendered sequence.

A frontend's images of a `slam sim` folder (its preprocessing at its own scale, as `slam run` feeds them, or the
simulator's clean target for clean-oracle, which runs as raw-ir) are preprocessed and their features extracted once;
one monocular SLAM per variant (`default`: SlamConfig as `slam run` sets it for the frontend) then takes each frame
in turn, the order rotating from frame to frame, so a drift in the machine's speed (seen here: the same code 1.6×
faster one hour than the hour before) hits them alike. Reports the tracker's own time per tracked frame (mean,
median, and the mean's ratio to the first variant's), Lucas-Kanade's part, the ATE and whether --repeats rounds gave
the same trajectory. A variant is `default` or `field=value[,field=value]` changed from it. Run:
    OPENBLAS_NUM_THREADS=1 python -m bench.slam_lockstep \
        bench/results/slam-bench-quick/sequences/test-office_sq1_ell_seed0 --frontend clean-oracle \
        --variants flow_window=21 default
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
from pathlib import Path

import cv2
import numpy as np

from datasets.bag_reader import open_recording
from datasets.sim.truth import TruthReader
from datasets.trajectory import Trajectory
from denoise.registry import make_denoiser
from frontend.registry import make_extractor
from slam.config import SlamConfig
from slam.evaluation import ate
from slam.frontends import FRONTENDS, camera_for, frame_image
from slam.pipeline import ORACLE_FRONTEND, VOCABULARY_DIR
from slam.system import TRACKER_STAGES, Slam
from slam.vocabulary import Vocabulary


def parse_variant(text: str, config: SlamConfig) -> SlamConfig:
    """`default` (`config`), or comma-separated `field=value` overrides of it (values typed like the field)."""
    if text == "default":
        return config
    types = {f.name: type(getattr(config, f.name)) for f in dataclasses.fields(config)}
    changes = {}
    for item in text.split(","):
        name, _, value = item.partition("=")
        if name not in types:
            raise SystemExit(f"--variants {text}: SlamConfig has no field {name!r}")
        changes[name] = value.lower() in ("1", "true", "yes") if types[name] is bool else types[name](value)
    return dataclasses.replace(config, **changes)


def load(folder: Path, frontend: str):
    """The tracked camera, its ground truth and per-frame (t, features, image) of a `slam sim` folder."""
    oracle = frontend == ORACLE_FRONTEND
    choice = FRONTENDS["raw-ir" if oracle else frontend]
    truth = TruthReader(folder / "truth") if oracle else None
    denoiser = None if oracle else make_denoiser(choice.denoiser)
    extractor = make_extractor("orb", top_k=1000)
    with open_recording(folder / "seq.bag") as rec:
        camera, T_ir1_cam = camera_for(choice, rec.rig, str(folder))
        camera = camera.scaled(choice.scale) if choice.scale != 1.0 else camera
        gt = Trajectory(rec.ground_truth.t, rec.ground_truth.poses @ T_ir1_cam)
        frames = []
        for frame in rec.frames(depth=False, color=choice.stream == "color", ir2=False):
            if oracle:
                image = truth.clean(frame.index, (camera.height, camera.width))
            else:
                raw = frame_image(choice, frame)
                if choice.scale != 1.0:
                    raw = cv2.resize(raw, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
                image = denoiser(raw)
            frames.append((frame.t, extractor.extract(image), image))
    return camera, gt, frames


def lockstep(camera, frames, configs: list[SlamConfig], vocabulary: Vocabulary):
    """One SLAM per config, fed each frame in turn: per config the tracker's own ms and Lucas-Kanade's per tracked
    frame, and the trajectory."""
    slams = [Slam(camera, "mono", config, vocabulary=vocabulary) for config in configs]
    tracker, flow = [[] for _ in configs], [[] for _ in configs]
    for i, (t, features, image) in enumerate(frames):
        for k in np.roll(np.arange(len(configs)), i):
            r = slams[k].process(t, features, None, image)
            if any(s in r.latency_ms for s in TRACKER_STAGES):
                tracker[k].append(sum(r.latency_ms.get(s, 0.0) for s in TRACKER_STAGES))
                flow[k].append(r.latency_ms.get("optical_flow", 0.0))
    for slam in slams:
        slam.finish()
    return [(np.array(tracker[k]), np.array(flow[k]), slams[k].trajectory()) for k in range(len(configs))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path, help="a `slam sim` output folder (seq.bag, truth/)")
    parser.add_argument("--frontend", default=ORACLE_FRONTEND, choices=[*FRONTENDS, ORACLE_FRONTEND])
    parser.add_argument("--variants", nargs="+", default=["default"],
                        help="`default` or field=value[,field=value] of SlamConfig, e.g. flow_window=11")
    parser.add_argument("--repeats", type=int, default=2, help="lockstep rounds (the trajectories must agree)")
    args = parser.parse_args()
    choice = FRONTENDS["raw-ir" if args.frontend == ORACLE_FRONTEND else args.frontend]
    configs = [parse_variant(v, SlamConfig(flow_window=choice.flow_window)) for v in args.variants]
    camera, gt, frames = load(args.sequence, args.frontend)
    vocabulary = Vocabulary.load(VOCABULARY_DIR / "orb.npz")
    rounds = [lockstep(camera, frames, configs, vocabulary) for _ in range(args.repeats)]
    print(f"{args.sequence.name}: {len(frames)} frames, {args.frontend} at {camera.width}×{camera.height}, ORB, mono, "
          f"{args.repeats} lockstep rounds")
    width = max(len(v) for v in args.variants)
    print(f"{'variant':>{width}s} {'tracker ms':>11s} {'median':>7s} {'LK ms':>6s} {'ratio':>6s} {'ATE m':>7s} "
          f"{'tracked':>8s} same")
    base = None
    for k, variant in enumerate(args.variants):
        runs = [r[k] for r in rounds]
        digests = {hashlib.sha256(tr.poses.tobytes()).hexdigest() for _, _, tr in runs}
        tracker = np.concatenate([r[0] for r in runs])
        base = base if base is not None else tracker.mean()
        traj = runs[0][2]
        rmse = f"{ate(gt, traj, 'sim3').stats.rmse:7.4f}" if len(traj) >= 3 else f"{'DNI':>7s}"
        print(f"{variant:>{width}s} {tracker.mean():11.2f} {np.median(tracker):7.2f} "
              f"{np.concatenate([r[1] for r in runs]).mean():6.2f} {tracker.mean() / base:6.2f} {rmse} "
              f"{len(traj):4d}/{len(frames):<3d} {'yes' if len(digests) == 1 else 'no'}")


if __name__ == "__main__":
    main()
