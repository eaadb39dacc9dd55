"""Tracker time and accuracy of SlamConfig variants, side by side on one rendered sequence.

A frontend's images of a `slam sim` folder (its preprocessing at its own scale, as `slam run` feeds them, or the
simulator's clean target for clean-oracle, which runs as raw-ir) are preprocessed and their features extracted once;
one SLAM per variant (monocular, or RGB-D with --mode rgbd; `default`: SlamConfig as `slam run` sets it for the
frontend) then takes each frame in turn, the order rotating from frame to frame, so a drift in the machine's speed
(seen here: the same code 1.6× faster one hour than the hour before) hits them alike. Reports the tracker's own time
per tracked frame (mean, median, and the mean's ratio to the first variant's), Lucas-Kanade's (or ICP's) part, the
ATE (and its share of a standing estimate's, over 0.3: held still) and whether --repeats rounds gave the same
trajectory. A variant is `default` or `field=value[,field=value]` changed from it. Run:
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
from slam.bench.plan import frontend_choice
from slam.config import SlamConfig
from slam.evaluation import ate, still_rmse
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


def load(folder: Path, frontend: str, with_depth: bool = False):
    """The tracked camera, its ground truth, the depth scale and per-frame (t, features, image, depth or None) of a
    `slam sim` folder."""
    oracle = frontend == ORACLE_FRONTEND
    choice = frontend_choice(frontend)
    truth = TruthReader(folder / "truth") if oracle else None
    denoiser = None if oracle else make_denoiser(choice.denoiser)
    extractor = make_extractor("orb", top_k=1000)
    with open_recording(folder / "seq.bag") as rec:
        camera, T_ir1_cam = camera_for(choice, rec.rig, str(folder))
        camera = camera.scaled(choice.scale) if choice.scale != 1.0 else camera
        gt = Trajectory(rec.ground_truth.t, rec.ground_truth.poses @ T_ir1_cam)
        frames = []
        depth_scale = rec.rig.depth_scale
        for frame in rec.frames(depth=with_depth, color=choice.stream == "color", ir2=False):
            if oracle:
                image = truth.clean(frame.index, (camera.height, camera.width))
            else:
                raw = frame_image(choice, frame)
                if choice.scale != 1.0:
                    raw = cv2.resize(raw, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
                image = denoiser(raw)
            depth = frame.depth if with_depth else None
            if depth is not None and choice.scale != 1.0:
                depth = cv2.resize(depth, (camera.width, camera.height), interpolation=cv2.INTER_NEAREST)
            frames.append((frame.t, extractor.extract(image), image, depth))
    return camera, gt, depth_scale, frames


def lockstep(camera, frames, configs: list[SlamConfig], vocabulary: Vocabulary, mode: str):
    """One SLAM per config, fed each frame in turn: per config the tracker's own ms and its main stage's (the
    optical flow in monocular, ICP in RGB-D) per tracked frame, and the trajectory."""
    slams = [Slam(camera, mode, config, vocabulary=vocabulary) for config in configs]
    main_stage = "depth_odometry" if mode == "rgbd" else "optical_flow"
    tracker, stage = [[] for _ in configs], [[] for _ in configs]
    for i, (t, features, image, depth) in enumerate(frames):
        for k in np.roll(np.arange(len(configs)), i):
            r = slams[k].process(t, features, depth, image)
            if any(s in r.latency_ms for s in TRACKER_STAGES):
                tracker[k].append(sum(r.latency_ms.get(s, 0.0) for s in TRACKER_STAGES))
                stage[k].append(r.latency_ms.get(main_stage, 0.0))
    for slam in slams:
        slam.finish()
    return [(np.array(tracker[k]), np.array(stage[k]), slams[k].trajectory()) for k in range(len(configs))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path, help="a `slam sim` output folder (seq.bag, truth/)")
    parser.add_argument("--frontend", default=ORACLE_FRONTEND, choices=[*FRONTENDS, ORACLE_FRONTEND])
    parser.add_argument("--variants", nargs="+", default=["default"],
                        help="`default` or field=value[,field=value] of SlamConfig, e.g. flow_window=11")
    parser.add_argument("--mode", choices=["mono", "rgbd"], default="mono", help="rgbd: with the depth aligned to IR1")
    parser.add_argument("--repeats", type=int, default=2, help="lockstep rounds (the trajectories must agree)")
    args = parser.parse_args()
    choice = frontend_choice(args.frontend)
    if args.mode == "rgbd" and choice.stream != "ir":
        raise SystemExit(f"--mode rgbd: the depth is aligned to IR1, so it needs an IR frontend, not {args.frontend}")
    camera, gt, depth_scale, frames = load(args.sequence, args.frontend, with_depth=args.mode == "rgbd")
    base = SlamConfig(flow_window=choice.flow_window, depth_scale=depth_scale)
    configs = [parse_variant(v, base) for v in args.variants]
    vocabulary = Vocabulary.load(VOCABULARY_DIR / "orb.npz")
    rounds = [lockstep(camera, frames, configs, vocabulary, args.mode) for _ in range(args.repeats)]
    print(f"{args.sequence.name}: {len(frames)} frames, {args.frontend} at {camera.width}×{camera.height}, ORB, "
          f"{args.mode}, {args.repeats} lockstep rounds")
    width = max(len(v) for v in args.variants)
    stage = "ICP ms" if args.mode == "rgbd" else "LK ms"
    print(f"{'variant':>{width}s} {'tracker ms':>11s} {'median':>7s} {stage:>6s} {'ratio':>6s} {'ATE m':>7s} "
          f"{'still':>6s} {'tracked':>8s} same")
    base = None
    for k, variant in enumerate(args.variants):
        runs = [r[k] for r in rounds]
        digests = {hashlib.sha256(tr.poses.tobytes()).hexdigest() for _, _, tr in runs}
        tracker = np.concatenate([r[0] for r in runs])
        base = base if base is not None else tracker.mean()
        traj = runs[0][2]
        alignment = "se3" if args.mode == "rgbd" else "sim3"
        if len(traj) >= 3:
            result = ate(gt, traj, alignment)
            rmse = f"{result.stats.rmse:7.4f} {result.stats.rmse / still_rmse(result.gt):6.2f}"
        else:
            rmse = f"{'DNI':>7s} {'':6s}"
        print(f"{variant:>{width}s} {tracker.mean():11.2f} {np.median(tracker):7.2f} "
              f"{np.concatenate([r[1] for r in runs]).mean():6.2f} {tracker.mean() / base:6.2f} {rmse} "
              f"{len(traj):4d}/{len(frames):<3d} {'yes' if len(digests) == 1 else 'no'}")


if __name__ == "__main__":
    main()
