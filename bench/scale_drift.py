"""Where a monocular map's scale drifts: `slam run` with each keyframe's points compared with the recording's depth
(docs/denoiser-dark.md "Loops on the dark laps").

python -m bench.scale_drift -- SLAM-RUN-ARGS (BAG first; the bag needs an aligned depth stream, read here only)

For every keyframe after local mapping: the median of map depth / sensor depth (map units per metre) over the points
it sees that existed before it, and over the points made with it. A map that keeps its scale has one ratio for both;
new points nearer than the old ones (a smaller ratio) mean the mapping pulls the map in, equal ratios that fall
over time mean the poses do. The depth never reaches the run.
"""
import sys

import numpy as np

import slam.keyframing as kfm
import slam.local_mapping as lm
from datasets.bag_reader import open_recording
from slam.cli import main as slam_main
from slam.geometry import invert, transform


def main() -> int:
    run_args = [a for a in sys.argv[1:] if a != "--"]
    with open_recording(run_args[0]) as rec:
        depth_at = {round(f.t, 3): f.depth.copy() for f in rec.frames(depth=True, color=False, ir2=False)}
    first_new = {}
    insert, process = kfm.Keyframing._insert_keyframe, lm.LocalMapper.process_keyframe

    def noted_insert(self, index, t, *a, **k):
        first_new[round(t, 3)] = len(self.map.points)
        return insert(self, index, t, *a, **k)

    def measured_process(self, kf, *a, **k):
        lat = process(self, kf, *a, **k)
        depth = depth_at.get(round(kf.t, 3))
        seen = np.flatnonzero(kf.point_ids >= 0)
        if depth is None or first_new.get(round(kf.t, 3)) is None or not len(seen):
            return lat
        ids = kf.point_ids[seen]
        alive = self.map.points.alive[ids]
        seen, ids = seen[alive], ids[alive]
        z_map = transform(invert(kf.T_world_cam), self.map.points.position[ids])[:, 2]
        f = depth.shape[1] / kf.features.image_size[0]
        uv = np.round(kf.features.keypoints[seen] * f).astype(int)
        uv = np.clip(uv, 0, [depth.shape[1] - 1, depth.shape[0] - 1])
        z_true = depth[uv[:, 1], uv[:, 0]] * 1e-3
        ok = (z_true > 0) & (z_map > 0)
        new = ids >= first_new[round(kf.t, 3)]
        old_r, new_r = z_map[ok & ~new] / z_true[ok & ~new], z_map[ok & new] / z_true[ok & new]
        print(f"kf {kf.id:3d} t {kf.t - min(depth_at):5.1f}: map/sensor depth, old points "
              f"{np.median(old_r) if len(old_r) else float('nan'):.3f} ({len(old_r)}), new "
              f"{np.median(new_r) if len(new_r) else float('nan'):.3f} ({len(new_r)})")
        return lat

    kfm.Keyframing._insert_keyframe, lm.LocalMapper.process_keyframe = noted_insert, measured_process
    return slam_main(["run", *run_args])


if __name__ == "__main__":
    sys.exit(main())
