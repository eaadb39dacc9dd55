"""SLAM latency per stage on the synthetic room at ~1000 keypoints per frame (no networks: features are given).

The tracker's own work (local-map lookup, guided matching, PnP RANSAC, motion-only BA, local-map search, keyframe
decision) is reported per frame; local mapping (cull, triangulate, fuse, local BA in GTSAM) and loop closure run
synchronously on keyframes and are reported per keyframe and amortised per frame. Also the ATE, as a sanity check
that the timed run tracked. Run:
    python -m bench.slam_tracker_latency [--features 1000] [--every 2] [--modes mono rgbd]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from datasets.camera import D455_IR_640
from datasets.sim.trajectories import decimate, make_trajectory
from slam.evaluation import ate, path_length
from slam.results import TrackingState
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import TRACKER_STAGES, Slam

MAPPING_STAGES = ("mapping_cull", "mapping_triangulate", "mapping_fuse", "mapping_local_ba")


def run_once(mode: str, n_features: int, every: int, seq: str) -> None:
    gt = decimate(make_trajectory(seq, np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5]), seed=1), every)
    world = make_room(n_landmarks=8 * n_features, seed=2)
    sensor = SensorModel(max_features=n_features)
    frames = list(sequence(world, D455_IR_640, gt, sensor, seed=3, with_depth=mode == "rgbd"))
    slam = Slam(D455_IR_640, mode)
    tracker_ms = []
    t0 = time.perf_counter()
    for f in frames:
        r = slam.process(f.t, f.features, f.depth)
        if r.state is TrackingState.OK and not r.initialised:
            tracker_ms.append(sum(r.latency_ms.get(s, 0.0) for s in TRACKER_STAGES))
    wall = time.perf_counter() - t0
    st = slam.stats
    n_kp = np.mean([len(f.features) for f in frames])
    err = ate(gt, slam.trajectory(), "sim3" if mode == "mono" else "se3").stats.rmse
    print(f"\n== {mode}: {seq} at {30 / every:.0f} fps, {len(frames)} frames, "
          f"{n_kp:.0f} keypoints/frame, {st.n_keyframes} keyframes, {st.n_map_points} points, "
          f"tracked {st.n_tracked}/{st.n_frames}, ATE {err * 100:.2f} cm ({err / path_length(gt) * 100:.2f}% of path)")
    print(f"{'stage':24s} {'mean ms':>8s} {'p95 ms':>8s} {'n':>5s}")
    for s in TRACKER_STAGES + ("init",) + MAPPING_STAGES + ("mapping", "loop"):
        if s in st.latency:
            v = st.latency[s]
            print(f"{s:24s} {v.mean_ms:8.2f} {v.p95_ms:8.2f} {v.n:5d}")
    t = np.array(tracker_ms)
    mapping = st.latency["mapping"].mean_ms * st.latency["mapping"].n / max(len(frames), 1) if "mapping" in st.latency \
        else 0.0
    print(f"{'tracker total / frame':24s} {t.mean():8.2f} {np.percentile(t, 95):8.2f} {len(t):5d}")
    print(f"{'mapping amortised/frame':24s} {mapping:8.2f}")
    print(f"wall {wall:.1f} s = {wall / len(frames) * 1e3:.1f} ms/frame including mapping")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--features", type=int, default=1000)
    parser.add_argument("--every", type=int, default=2, help="keep every n-th frame of the 30 fps path")
    parser.add_argument("--seq", default="sq1", choices=("fb", "sq1", "sq2"))
    parser.add_argument("--modes", nargs="+", default=["mono", "rgbd"], choices=("mono", "rgbd"))
    args = parser.parse_args()
    for mode in args.modes:
        run_once(mode, args.features, args.every, args.seq)


if __name__ == "__main__":
    main()
