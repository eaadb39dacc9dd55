"""One recording through the whole chain: preprocess, extract, track, map, close loops, evaluate, write the outputs.

`slam run` is this function behind a command line; `slam bench` calls it once per (sequence, frontend, seed).
Into `out`: trajectory.tum (every tracked frame), keyframes.tum, report.json / report.md and, with ground truth,
ATE and RPE in the report. Ctrl-C stops reading and the outputs of the frames processed so far are still written
(the report says interrupted). Only what a real D455 bag carries is used: simulator truth is read only for the
benchmark's oracle row (`oracle_truth`), which `slam run` cannot ask for.
"""
from __future__ import annotations

import sys
import time
from array import array
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from datasets.bag_reader import open_recording
from datasets.errors import InputError
from datasets.trajectory import Trajectory, read_tum, write_tum
from slam.frame_stages import FrameWork, frame_chain, frame_source
from slam.frontends import FRONTENDS, camera_for
from slam.run_options import RunOptions, check_options, image_scale, resolve_mode, vocabulary_name
from slam.run_report import Accuracy, LoopRecord, RunReport
from slam.stages import StageChain

ORACLE_FRONTEND = "clean-oracle"  # `slam bench` only: the simulator's clean target in place of the preprocessing
VOCABULARY_DIR = Path(__file__).resolve().parent / "vocabularies"  # shipped place-recognition vocabularies


def stage_stats(samples: dict[str, array | list[float]]) -> dict[str, dict[str, float]]:
    """Per stage: mean, median, p95 and std (std lets a benchmark pool several runs' latencies)."""
    return {k: {"mean": float(np.mean(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                "std": float(np.std(v))}
            for k, v in samples.items() if v}


def chain_latency(chain: StageChain) -> dict[str, array]:
    """The stages' own work per frame (read: the recording's reading and decoding) and each one's wait for its
    input; queue_wait/track is the tracker's wait for extracted frames (threaded stages only)."""
    out = {"read": chain.times["source"].work_ms}
    for name, times in chain.times.items():
        if name != "source":
            out[name] = times.work_ms
            out[f"queue_wait/{name}"] = times.wait_ms
    out["queue_wait/track"] = chain.consumer_wait_ms
    return out


def accuracy(gt: Trajectory, est: Trajectory, mode: str):
    """(Accuracy, the AteResult it came from): ATE (Sim(3)-aligned for monocular, SE(3) for RGB-D) and RPE; None
    with fewer than 3 matched poses. The AteResult's alignment draws the truth in the estimate's frame."""
    from slam.evaluation import ate, path_length, rpe, still_rmse

    if len(est) < 3:
        return None
    alignment = "se3" if mode == "rgbd" else "sim3"
    try:
        result = ate(gt, est, align=alignment)
        rel = rpe(gt, est, delta=1, scale=result.alignment.scale)
    except ValueError:
        return None
    s = result.stats
    return Accuracy(alignment=alignment, ate_rmse=s.rmse, ate_mean=s.mean, ate_std=s.std,
                    rpe_rmse=rel.rmse, scale=result.alignment.scale, n_poses=s.n, path_length=path_length(result.gt),
                    estimated_path_length=path_length(result.aligned), still_rmse=still_rmse(result.gt)), result


def loop_records(slam, gt: Trajectory | None, mode: str) -> list[LoopRecord]:
    """Every verified loop of a run, checked against the ground truth where there is one."""
    from slam.evaluation import relative_pose_error

    records = []
    for lc in slam.loop_closures:
        t_q, t_m = slam.map.keyframes[lc.query_kf].t, slam.map.keyframes[lc.match_kf].t
        error = relative_pose_error(gt, t_m, t_q, lc.T_match_query) if gt is not None else None
        records.append(LoopRecord(t_q, t_m, lc.n_inliers, lc.accepted, lc.external,
                                  rotation_error_deg=error[0] if error else None,
                                  translation_error_m=error[1] if error and mode == "rgbd" else None))
    return records


def open_run_recording(bag: Path, options: RunOptions):
    """The recording with the run's topics and calibration (--calibration read here: its errors name the file)."""
    from datasets.calibration import read_calibration

    calibration = read_calibration(options.calibration) if options.calibration else None
    return open_recording(bag, ir_topic=options.ir_topic, depth_topic=options.depth_topic,
                          color_topic=options.color_topic, calibration=calibration)


def _depth_odometry_state(options: RunOptions) -> str:
    if options.mode != "rgbd":
        return "off (monocular)"
    return "on" if options.depth_odometry else "off (--no-depth-odometry)"


def _vocabulary(options: RunOptions):
    """The vocabulary for loop closure and relocalisation, or None with the reason it is off."""
    from slam.vocabulary import Vocabulary

    if not options.loop_closure:
        return None, "off (--no-loop)"
    name = vocabulary_name(options.features, options.feature_weights)
    path = options.vocabulary or VOCABULARY_DIR / f"{name}.npz"
    if options.vocabulary is None and not path.is_file():
        return None, f"off (no shipped vocabulary for {name} features; give --vocabulary)"
    return Vocabulary.load(path), "on"


def frame_matcher(options: RunOptions, extractor):
    """LightGlue for loop verification and relocalisation when --matcher asks for it (None: the tracker's matcher),
    checked against the extractor's descriptors before the first frame."""
    if options.matcher != "lightglue":
        return None
    from frontend.lightglue import LightGlueMatcher

    matcher = LightGlueMatcher(options.features, options.matcher_weights)
    hint = (": ALIKED's LightGlue was trained on aliked-n16, add --feature-weights aliked-n16"
            if options.features == "aliked" and options.matcher_weights is None else "")
    matcher.check_descriptors(extractor.descriptor_dim, extractor.binary, hint)
    return matcher


def run_recording(bag: Path, out: Path, options: RunOptions, *, denoiser=None, leave_progress: bool = True,
                  oracle_truth: Path | None = None, source=None) -> RunReport:
    """Run SLAM over `bag` into `out` and return the report (also written there as report.json / report.md).

    `denoiser` reuses an already built preprocessing model (a benchmark builds each once); by default the one of
    `options.frontend` is built here. `leave_progress=False` clears the per-frame bar when the run ends.
    `oracle_truth` (a `slam sim` truth folder; `slam bench` only, never `slam run`) feeds the tracker the clean
    target of each IR frame instead of the preprocessed one: an upper bound that tells a denoiser's failure from
    the SLAM's own; the report names the frontend ORACLE_FRONTEND. `source` is an opened recording to read instead
    of `bag` (a datasets.live.LiveCamera; `bag` then only names it), closed here.
    """
    check_options(options)
    choice = FRONTENDS[options.frontend]
    import torch

    from denoise.registry import make_denoiser
    from frontend.registry import make_extractor
    from slam.config import SlamConfig
    from slam.system import TRACKER_STAGES, Slam

    torch.set_num_threads(options.threads)
    with source if source is not None else open_run_recording(bag, options) as rec:
        mode, mode_choice = resolve_mode(options.mode, rec.streams, options.frontend)
        options = replace(options, mode=mode)
        camera, T_ir1_cam = camera_for(choice, rec.rig, str(bag))
        truth = None
        if oracle_truth is not None:
            from datasets.sim.truth import TruthReader

            if choice.stream != "ir":
                raise InputError(f"{ORACLE_FRONTEND}: the clean target is in IR1, so it needs an IR frontend")
            truth = TruthReader(oracle_truth)
        if denoiser is None:
            denoiser = make_denoiser(choice.denoiser, weights=options.weights)
        denoiser.reset()  # a multi-frame denoiser shared across runs (slam bench) must not see the last run's frames
        extractor = make_extractor(options.features, weights=options.feature_weights, top_k=options.top_k)
        vocabulary, loop_state = _vocabulary(options)
        keyframe_matcher = frame_matcher(options, extractor)
        out.mkdir(parents=True, exist_ok=True)
        if options.mode == "rgbd" and "depth" not in rec.streams:
            raise InputError(f"{bag}: --mode rgbd needs a depth stream and the recording has none")
        scale = image_scale(options)
        if scale != 1.0:
            camera = camera.scaled(scale)
        gt = read_tum(options.gt) if options.gt else rec.ground_truth
        if gt is not None and choice.stream == "color":
            gt = Trajectory(gt.t, gt.poses @ T_ir1_cam)  # ground truth of IR1 moved onto the colour camera
        total = rec.frame_count  # None for a camera: it runs until Ctrl-C
        if options.max_frames:
            total = min(total or options.max_frames, options.max_frames)
        config = SlamConfig(loop_closure=vocabulary is not None, depth_scale=rec.rig.depth_scale,
                            depth_odometry=options.depth_odometry, flow_window=choice.flow_window)
        slam = Slam(camera, mode=options.mode, config=config, vocabulary=vocabulary,
                    concurrent_mapping=not options.serial, frame_matcher=keyframe_matcher)
        logger = None
        if options.rrd:
            from viz.rerun_log import RunLogger

            logger = RunLogger(options.rrd, camera, name=f"{bag.stem}_{options.frontend}")
        latency: dict[str, array] = {}  # stage -> every frame's ms, packed: a long run keeps them all
        init_frame, n, interrupted, wall_s = None, 0, False, 0.0
        bar = tqdm(total=total, desc=f"slam {options.frontend}", unit="frame", disable=None, file=sys.stderr,
                   leave=leave_progress)
        wants_depth = options.mode == "rgbd" or denoiser.uses_depth  # a fusing denoiser reads depth in mono too
        if denoiser.uses_depth and "depth" not in rec.streams:
            print(f"{bag}: no depth stream: {denoiser.name} {denoiser.without_depth}", file=sys.stderr)
        frames = rec.frames(depth=wants_depth, color=choice.stream == "color", ir2=False)

        def preprocess(work: FrameWork):
            if torch.get_num_threads() != options.threads:  # the setting is per thread: this may be a stage's
                torch.set_num_threads(options.threads)
            if truth is not None:
                return truth.clean(work.frame.index, (camera.height, camera.width))
            depth = work.depth
            return denoiser.denoise_view(work.image, None if depth is None else depth * rec.rig.depth_scale, camera,
                                         work.frame.t)

        chain = frame_chain(frame_source(frames, choice, camera, scale, total), preprocess, extractor.extract,
                            threaded=not options.serial, live=rec.frame_count is None)
        t_start = time.perf_counter()
        try:
            with chain:
                for work in chain:
                    t2 = time.perf_counter()
                    result = slam.process(work.frame.t, work.features,
                                          work.depth if options.mode == "rgbd" else None, work.clean)
                    t3 = time.perf_counter()
                    latency.setdefault("track_total", array("d")).append((t3 - t2) * 1e3)
                    mapped = slam.pop_mapping_latency()
                    for stage, ms in {**result.latency_ms, **mapped}.items():
                        latency.setdefault(f"slam/{stage}", array("d")).append(ms)
                    if any(stage in result.latency_ms for stage in TRACKER_STAGES):  # a frame the tracker worked on
                        latency.setdefault("tracker", array("d")).append(
                            sum(result.latency_ms.get(s, 0.0) for s in TRACKER_STAGES))
                    if result.initialised and init_frame is None:
                        init_frame = n
                    if logger is not None:
                        image = work.image
                        logger.log_frame(n, work.frame.t,
                                         image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY),
                                         work.clean, work.features.keypoints, result.T_world_cam,
                                         result.state.value, {**result.latency_ms, **mapped,
                                                              "preprocess": work.preprocess_ms,
                                                              "extract": work.extract_ms},
                                         n_inliers=result.n_inliers)
                    n += 1
                    wall_s = time.perf_counter() - t_start
                    bar.update(1)
                    bar.set_postfix(state=result.state.value, inliers=result.n_inliers, kf=slam.stats.n_keyframes)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
        latency.update(chain_latency(chain))
        if n == 0:
            if interrupted:
                raise KeyboardInterrupt
            raise InputError(f"{bag}: no usable {choice.stream} frames")
        if not interrupted:
            slam.finish()
        est = slam.trajectory()
        write_tum(out / "trajectory.tum", est)
        write_tum(out / "keyframes.tum", slam.keyframe_trajectory())
        scored = accuracy(gt, est, options.mode) if gt is not None and init_frame is not None else None
        stats = slam.stats
        report = RunReport(
            bag=str(bag), frontend=options.frontend if truth is None else ORACLE_FRONTEND, features=options.features,
            mode=options.mode, mode_choice=mode_choice, image_scale=scale, frames=n,
            tracked=stats.n_tracked, keyframes=stats.n_keyframes, keyframes_culled=stats.n_keyframes_culled,
            map_points=stats.n_map_points,
            initialised_at_frame=init_frame, lost=stats.n_lost, relocalisations=stats.n_relocalisations,
            reinitialisations=stats.n_reinitialisations, init_failure=slam.init_failure if init_frame is None else "",
            loops_accepted=stats.n_loops_accepted, loops_rejected=stats.n_loops_rejected, loop_closure=loop_state,
            interrupted=interrupted, latency_ms=stage_stats(latency), depth_posed=stats.n_depth_posed,
            frames_dropped=None if rec.frame_count is not None else getattr(rec, "dropped", 0) + chain.dropped,
            stages="serial" if options.serial else "threaded", wall_s=wall_s, wall_fps=n / wall_s if wall_s else None,
            depth_odometry=_depth_odometry_state(options),
            accuracy=scored[0] if scored else None,
            loops=loop_records(slam, gt, options.mode))
        report.write(out)
        if logger is not None:
            logger.log_map(n, est.t[-1] if len(est) else 0.0, slam.map_points())
            if len(est):
                logger.log_final_trajectory(est)
            if scored:
                ate_result = scored[1]
                logger.log_ground_truth(ate_result.alignment.to_estimate_frame(gt.positions))
                logger.log_errors(ate_result.aligned.t, ate_result.errors)
            logger.close()
    return report
