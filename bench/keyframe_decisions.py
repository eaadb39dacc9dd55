"""Why a run makes its keyframes: `slam run` with every keyframe decision and optical-flow step counted
(docs/robustness.md "Keyframes at 30 Hz").

python -m bench.keyframe_decisions [--log FILE.jsonl] -- SLAM-RUN-ARGS (e.g. BAG --frontend ir-fusion --mode mono)

Prints how many tracked frames became keyframes, which condition fired (tracked share under the ratio of the
reference keyframe's determined points, or the longest interval), the tracked share one frame after a keyframe
(low there: the matches are few, not the reference old), and the share of tracks optical flow kept."""
import argparse
import json
import sys

import numpy as np

import slam.keyframing
import slam.system
from slam.cli import main as slam_main
from slam.config import SlamConfig


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--log", help="also write every decision as a JSON line here")
    p.add_argument("run_args", nargs=argparse.REMAINDER)
    args = p.parse_args()
    decisions, flow = [], [0, 0]
    due, follow = slam.keyframing.keyframe_due, slam.system.follow

    def counted_due(since_s: float, n_inliers: int, ref_tracked: int, config: SlamConfig, *rest) -> bool:
        made = due(since_s, n_inliers, ref_tracked, config, *rest)
        decisions.append(dict(since_s=since_s, n_inliers=n_inliers, ref_tracked=ref_tracked, keyframe=made,
                              ratio=n_inliers < config.keyframe_tracked_ratio * ref_tracked))
        return made

    def counted_follow(*a, **k):
        uv, keep = follow(*a, **k)
        flow[0], flow[1] = flow[0] + len(keep), flow[1] + int(keep.sum())
        return uv, keep

    slam.keyframing.keyframe_due, slam.system.follow = counted_due, counted_follow
    rc = slam_main(["run", *[a for a in args.run_args if a != "--"]])
    if args.log:
        with open(args.log, "w") as f:
            f.writelines(json.dumps(d) + "\n" for d in decisions)
    made = [d for d in decisions if d["keyframe"]]
    by_ratio = sum(d["ratio"] for d in made)
    after = [d["n_inliers"] / d["ref_tracked"] for prev, d in zip(decisions, decisions[1:])
             if prev["keyframe"] and d["ref_tracked"]]
    print(f"keyframe decisions: {len(decisions)} tracked frames, {len(made)} keyframes ({by_ratio} by the tracked "
          f"share, {len(made) - by_ratio} by the longest interval)")
    if after:
        print(f"tracked share of the reference's determined points one frame after a keyframe: median "
              f"{np.median(after):.2f} ({len(after)} frames)")
    print(f"optical flow: {flow[1]} of {flow[0]} tracks kept" + (f" ({flow[1] / flow[0]:.0%})" if flow[0] else ""))
    return rc


if __name__ == "__main__":
    sys.exit(main())
