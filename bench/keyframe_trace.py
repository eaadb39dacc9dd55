"""Where an RGB-D run's poses go wrong, frame by frame: `slam run` with every tracked frame's pose source and every
keyframe's pose before and after local mapping logged, then compared with ground truth (docs/tracker-speed.md
"Fewer RGB-D keyframes"). Ground truth is read here only, after the run.

python -m bench.keyframe_trace --gt SEQ/groundtruth.tum --log OUT.jsonl -- SLAM-RUN-ARGS

Prints the frames whose step (from the frame before) is worst against the truth, with how each was posed: `depth`
(ICP from the motion model, the features agreeing), `refit` (the features' or the ICP-from-features pose), and on a
keyframe how far local mapping moved it."""
import argparse
import json
import sys

import numpy as np

import slam.keyframing
import slam.system
import slam.tracking
from datasets.trajectory import read_tum
from slam.cli import main as slam_main
from slam.geometry import invert, rotation_angle


def _moved(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    D = invert(T_a) @ T_b
    return float(np.linalg.norm(D[:3, 3])), float(np.degrees(rotation_angle(D[:3, :3])))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gt", required=True, help="ground-truth TUM file (read after the run, for the comparison)")
    p.add_argument("--log", help="write every frame's record as a JSON line here")
    p.add_argument("--worst", type=int, default=15)
    p.add_argument("run_args", nargs=argparse.REMAINDER)
    args = p.parse_args()
    frames: list[dict] = []
    state = {"refit": False, "associated": [], "associated_at": []}
    Slam, Tracker = slam.system.Slam, slam.tracking.Tracker
    accept, follow, local_mapping = Slam._accept, Slam._follow, slam.keyframing.Keyframing._local_mapping
    associate, process = Tracker.associate, Slam.process

    def traced_process(self, *a, **k):
        state["refit"], state["associated"], state["associated_at"] = False, [], []
        return process(self, *a, **k)

    def traced_associate(self, *a, **k):
        est = associate(self, *a, **k)
        state["associated"].append(est.n_inliers)  # the first: at the depth pose from the motion model
        state["associated_at"].append(est.T_world_cam.tolist())
        return est

    def traced_follow(self, *a, **k):
        state["refit"] = True  # the depth-predicted pose did not stand on its own
        return follow(self, *a, **k)

    def traced_accept(self, index, t, features, kp_depth, est, lat, relocalised):
        ref_tracked = int((self.map.points.n_obs[self.map.keyframe_points(self._ref_kf)] >= 1).sum())
        last_inliers = self._last_inliers
        result = accept(self, index, t, features, kp_depth, est, lat, relocalised)
        frames.append(dict(t=t, index=index, tracked=est.T_world_cam.tolist(), from_depth=bool(est.from_depth),
                           refit=state["refit"], n_inliers=est.n_inliers, ref_tracked=ref_tracked,
                           keyframe=bool(result.is_keyframe), ref_kf=self._ref_kf.id,
                           last_inliers=last_inliers, associated=state["associated"],
                           associated_at=state["associated_at"],
                           mapping_moved=state.pop("mapping_moved", None) if result.is_keyframe else None))
        return result

    def traced_local_mapping(self, kf, *a, **k):
        before = kf.T_world_cam.copy()
        lat = local_mapping(self, kf, *a, **k)
        state["mapping_moved"] = _moved(before, kf.T_world_cam)  # serial: the frame is recorded after this
        return lat

    Slam._accept, Slam._follow, slam.keyframing.Keyframing._local_mapping = \
        traced_accept, traced_follow, traced_local_mapping
    Tracker.associate, Slam.process = traced_associate, traced_process
    rc = slam_main(["run", *[a for a in args.run_args if a != "--"]])
    gt = read_tum(args.gt)
    by_t = {round(float(t), 4): P for t, P in zip(gt.t, gt.poses)}
    rows = []
    for prev, f in zip(frames, frames[1:]):
        g0, g1 = by_t.get(round(prev["t"], 4)), by_t.get(round(f["t"], 4))
        if g0 is None or g1 is None or f["index"] != prev["index"] + 1:
            continue
        err = _moved(invert(g0) @ g1, invert(np.array(prev["tracked"])) @ np.array(f["tracked"]))
        f["step_error"] = err
        rows.append((err[0], f))
    if args.log:
        with open(args.log, "w") as fh:
            fh.writelines(json.dumps(f) + "\n" for f in frames)
    kfs = [f for f in frames if f["keyframe"]]
    print(f"{len(frames)} tracked frames, {len(kfs)} keyframes; posed by depth {sum(f['from_depth'] for f in frames)}, "
          f"re-fitted (depth-predicted pose refused) {sum(f['refit'] for f in frames)}")
    for e, f in sorted(rows, key=lambda r: -r[0])[:args.worst]:
        how = ("refit " if f["refit"] else "") + ("depth" if f["from_depth"] else "features")
        mv = f["mapping_moved"]
        print(f"frame {f['index']}: step off by {e:.3f} m {f['step_error'][1]:.2f}°, {how}, {f['n_inliers']} inliers "
              f"of ref {f['ref_tracked']}" + (f", keyframe (mapping moved it {mv[0]:.3f} m {mv[1]:.2f}°)" if mv else ""))
    return rc


if __name__ == "__main__":
    sys.exit(main())
