"""`slam run BAG --frontend clear-ir`: preprocess, extract, track, map and close loops over a RealSense recording.

Into --out: trajectory.tum (every tracked frame), keyframes.tum, report.json / report.md (frames, keyframes, tracked
share, initialisation frame or DNI, loops, latency per stage) and, with ground truth (--gt, or in the bag), ATE and
RPE. --rrd FILE records the run for the rerun viewer. Ctrl-C stops reading and writes everything computed so far.
Only what a real D455 bag carries is used: simulator truth (clean targets, dot masks) is never read.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from datasets.bag_reader import open_recording
from datasets.camera import Camera
from datasets.errors import InputError
from datasets.info_command import add_topic_flags
from datasets.trajectory import Trajectory, read_tum, write_tum
from slam.frontends import FRONTENDS, camera_for, frame_image
from slam.results import TrackingState
from slam.run_report import Accuracy, RunReport

FEATURES = ("orb", "superpoint", "xfeat")
VOCABULARY_DIR = Path(__file__).resolve().parent / "vocabularies"  # shipped place-recognition vocabularies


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
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="stop after N frames")
    p.add_argument("--resize", type=float, default=1.0, metavar="S", help="scale images by S before everything")
    p.add_argument("--weights", type=Path, default=None, help="denoiser weights (default: the shipped file)")
    p.add_argument("--feature-weights", type=Path, default=None, help="extractor weights (superpoint)")
    p.add_argument("--vocabulary", type=Path, default=None, help="place-recognition vocabulary (.npz)")
    p.add_argument("--top-k", type=int, default=1000, help="keypoints per frame")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    add_topic_flags(p)


def _stage_stats(samples: dict[str, list[float]]) -> dict[str, dict[str, float]]:
    return {k: {"mean": float(np.mean(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}
            for k, v in samples.items() if v}


def _accuracy(gt: Trajectory, est: Trajectory, mode: str) -> Accuracy | None:
    from slam.evaluation import ate, path_length, rpe

    if len(est) < 3:
        return None
    try:
        result = ate(gt, est, align="se3" if mode == "rgbd" else "sim3")
        rel = rpe(gt, est, delta=1, scale=result.alignment.scale)
    except ValueError:
        return None
    s = result.stats
    return Accuracy(alignment="se3" if mode == "rgbd" else "sim3", ate_rmse=s.rmse, ate_mean=s.mean, ate_std=s.std,
                    rpe_rmse=rel.rmse, scale=result.alignment.scale, n_poses=s.n, path_length=path_length(result.gt))


def _vocabulary(args, features: str):
    """The vocabulary for loop closure and relocalisation, or None with the reason it is off."""
    from slam.vocabulary import Vocabulary

    if args.no_loop:
        return None, "off (--no-loop)"
    path = args.vocabulary or VOCABULARY_DIR / f"{features}.npz"
    if args.vocabulary is None and not path.is_file():
        return None, f"off (no shipped vocabulary for {features} features; give --vocabulary)"
    return Vocabulary.load(path), "on"


def run(args: argparse.Namespace) -> int:
    if args.resize <= 0 or args.resize > 4:
        raise InputError(f"--resize {args.resize}: expected a scale in (0, 4]")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be >= 1, got {args.max_frames}")
    choice = FRONTENDS[args.frontend]
    if args.mode == "rgbd" and choice.stream != "ir":
        raise InputError(f"--mode rgbd: depth is aligned to IR1, so it needs an IR frontend, not {args.frontend}")
    import torch

    from denoise.registry import make_denoiser
    from frontend.registry import make_extractor
    from slam.config import SlamConfig
    from slam.system import Slam

    torch.set_num_threads(args.threads)
    with open_recording(args.bag, ir_topic=args.ir_topic, depth_topic=args.depth_topic,
                        color_topic=args.color_topic) as rec:
        camera, T_ir1_cam = camera_for(choice, rec.rig, str(args.bag))
        denoiser = make_denoiser(choice.denoiser, weights=args.weights)
        extractor = make_extractor(args.features, weights=args.feature_weights, top_k=args.top_k)
        vocabulary, loop_state = _vocabulary(args, args.features)
        out: Path = args.out or Path("runs") / f"{args.bag.stem}_{args.frontend}"
        out.mkdir(parents=True, exist_ok=True)
        if args.mode == "rgbd" and "depth" not in rec.streams:
            raise InputError(f"{args.bag}: --mode rgbd needs a depth stream and the recording has none")
        if args.resize != 1.0:
            camera = camera.scaled(args.resize)
        gt = read_tum(args.gt) if args.gt else rec.ground_truth
        if gt is not None and choice.stream == "color":
            gt = Trajectory(gt.t, gt.poses @ T_ir1_cam)  # ground truth of IR1 moved onto the colour camera
        total = rec.topics[rec.streams["ir"].topic].count
        if args.max_frames:
            total = min(total, args.max_frames)
        config = SlamConfig(loop_closure=vocabulary is not None,
                            depth_scale=rec.rig.depth_scale)
        slam = Slam(camera, mode=args.mode, config=config, vocabulary=vocabulary)
        logger = None
        if args.rrd:
            from viz.rerun_log import RunLogger

            logger = RunLogger(args.rrd, camera, name=f"{args.bag.stem}_{args.frontend}")
            if gt is not None:
                logger.log_ground_truth(gt)
        latency: dict[str, list[float]] = {}
        init_frame, n, interrupted = None, 0, False
        bar = tqdm(total=total, desc=f"slam {args.frontend}", unit="frame", disable=None, file=sys.stderr)
        frames = rec.frames(depth=args.mode == "rgbd", color=choice.stream == "color", ir2=False)
        try:
            t_read = time.perf_counter()
            for frame in frames:
                if n >= total:
                    break
                if choice.stream == "ir" and frame.emitter_on is False:
                    continue  # emitter on/off mode: the dark frames carry no dots and no scene
                image = frame_image(choice, frame)
                if image is None:
                    continue
                if args.resize != 1.0:
                    image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
                depth = frame.depth
                if depth is not None and args.resize != 1.0:
                    depth = cv2.resize(depth, (camera.width, camera.height), interpolation=cv2.INTER_NEAREST)
                t0 = time.perf_counter()
                clean = denoiser(image)
                t1 = time.perf_counter()
                features = extractor.extract(clean)
                t2 = time.perf_counter()
                result = slam.process(frame.t, features, depth if args.mode == "rgbd" else None)
                t3 = time.perf_counter()
                for stage, ms in (("read", (t0 - t_read) * 1e3), ("preprocess", (t1 - t0) * 1e3),
                                  ("extract", (t2 - t1) * 1e3), ("track_total", (t3 - t2) * 1e3)):
                    latency.setdefault(stage, []).append(ms)
                for stage, ms in result.latency_ms.items():
                    latency.setdefault(f"slam/{stage}", []).append(ms)
                if result.initialised and init_frame is None:
                    init_frame = n
                if logger is not None:
                    logger.log_frame(n, frame.t, image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY),
                                     clean, features.keypoints, result.T_world_cam, result.state.value,
                                     {**result.latency_ms, "preprocess": (t1 - t0) * 1e3,
                                      "extract": (t2 - t1) * 1e3}, n_inliers=result.n_inliers)
                n += 1
                bar.update(1)
                bar.set_postfix(state=result.state.value, inliers=result.n_inliers, kf=slam.stats.n_keyframes)
                t_read = time.perf_counter()
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
        if n == 0:
            raise InputError(f"{args.bag}: no usable {choice.stream} frames")
        if not interrupted:
            slam.finish()
        est = slam.trajectory()
        write_tum(out / "trajectory.tum", est)
        write_tum(out / "keyframes.tum", slam.keyframe_trajectory())
        stats = slam.stats
        report = RunReport(
            bag=str(args.bag), frontend=args.frontend, features=args.features, mode=args.mode, frames=n,
            tracked=stats.n_tracked, keyframes=stats.n_keyframes, map_points=stats.n_map_points,
            initialised_at_frame=init_frame, lost=stats.n_lost, relocalisations=stats.n_relocalisations,
            loops_accepted=stats.n_loops_accepted, loops_rejected=stats.n_loops_rejected, loop_closure=loop_state,
            interrupted=interrupted, latency_ms=_stage_stats(latency),
            accuracy=_accuracy(gt, est, args.mode) if gt is not None and init_frame is not None else None)
        report.write(out)
        if logger is not None:
            logger.log_map(n, est.t[-1] if len(est) else 0.0, slam.map_points())
            if len(est):
                logger.log_final_trajectory(est)
            logger.close()
    print(report.headline())
    print(f"outputs in {out}/ (trajectory.tum, keyframes.tum, report.md, report.json)"
          + (f"; rerun recording {args.rrd}" if args.rrd else ""))
    return 130 if interrupted else 0
