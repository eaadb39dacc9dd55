"""The worst frame-to-frame steps of an estimate against ground truth: where a run broke (docs/robustness.md).

python -m bench.step_errors RUN/trajectory.tum SEQ/groundtruth.tum [--worst 12] [--segments 0 60 300 ...]

`--segments`: the mean step error and mean true step (camera frame, mm) between those frame numbers, which shows a
speed the estimate keeps short or carries on (a bias) where the worst steps show only jumps."""
import argparse

import numpy as np

from datasets.trajectory import read_tum
from slam.geometry import invert, rotation_angle

STAMP_MATCH_S = 1e-4


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("estimate")
    p.add_argument("ground_truth")
    p.add_argument("--worst", type=int, default=12)
    p.add_argument("--segments", type=int, nargs="+", default=[], help="frame numbers bounding the segments")
    args = p.parse_args()
    est, gt = read_tum(args.estimate), read_tum(args.ground_truth)
    nearest = np.searchsorted(gt.t, est.t).clip(1, len(gt.t) - 1)
    nearest -= np.abs(gt.t[nearest - 1] - est.t) < np.abs(gt.t[nearest] - est.t)
    matched = np.abs(gt.t[nearest] - est.t) <= STAMP_MATCH_S
    rows = []
    for k in range(1, len(est.t)):
        if not (matched[k] and matched[k - 1]):
            continue
        step_est = invert(est.poses[k - 1]) @ est.poses[k]
        step_true = invert(gt.poses[nearest[k - 1]]) @ gt.poses[nearest[k]]
        error = invert(step_true) @ step_est
        rows.append((k, np.linalg.norm(error[:3, 3]), np.degrees(rotation_angle(error[:3, :3])),
                     np.degrees(rotation_angle(step_true[:3, :3])), np.linalg.norm(step_true[:3, 3]),
                     *(step_est[:3, 3] - step_true[:3, 3]), *step_true[:3, 3]))
    r = np.array(rows)
    print(f"{len(r)} steps; median error {np.median(r[:, 1]) * 1e3:.1f} mm, {np.median(r[:, 2]):.2f}°")
    for k, t_err, r_err, r_true, t_true, *_ in r[np.argsort(-r[:, 1])][:args.worst]:
        print(f"frame {int(k)}: off by {t_err:.3f} m, {r_err:.2f}° (true step {t_true:.3f} m, {r_true:.2f}°)")
    for a, b in zip(args.segments, args.segments[1:]):
        seg = r[(r[:, 0] >= a) & (r[:, 0] < b)]
        if len(seg):
            print(f"frames {a}-{b}: mean step error {np.round(seg[:, 5:8].mean(0) * 1e3, 1)} mm, mean true step "
                  f"{np.round(seg[:, 8:11].mean(0) * 1e3, 1)} mm (x right, y down, z forward)")


if __name__ == "__main__":
    main()
