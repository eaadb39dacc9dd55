"""What a long `slam run` holds, frame by frame: the map's sizes beside the process's resident memory.

bench/memory_growth.py says whether the peak grows with the recording; this says what grows. It runs `slam run`'s
own chain in this process (serial, one thread) and, every --every frames, writes one JSON line: RSS; glibc's heap in
use, free inside it and mmapped; live and culled keyframes, live points and point rows, live and total observation
rows, the bytes the live keyframes' features hold, the place-recognition rows, loops accepted; how the newest
keyframe sees the map (old points re-tracked) and culling's redundancy measure over the keyframes it may take.
--set overrides SlamConfig fields, as bench/slam_config_run.py does.

    python -m bench.map_growth BAG --frontend clear-ir-fast --mode rgbd --max-frames 3000 --every 100 --log OUT.jsonl
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import resource
from pathlib import Path

import numpy as np

import slam.config
from bench.memory_growth import rss_mib
from bench.slam_config_run import overrides
from slam.pipeline import run_recording
from slam.run_options import RunOptions
from slam.system import Slam

OLD_KEYFRAMES = 40  # "an earlier lap's": first seen this many keyframes before (a 5 fps lap of test-office: ~73)


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                      "fsmblks", "uordblks", "fordblks", "keepcost")]


def _heap_mib() -> dict[str, float]:
    """glibc's own count (mallinfo2): bytes in use, free inside the heap (what fragmentation keeps resident), and
    mmapped blocks; empty where the C library has no mallinfo2."""
    try:
        fn = ctypes.CDLL(None).mallinfo2
    except AttributeError:
        return {}
    fn.restype = _MallInfo2
    m = fn()
    return {"heap_used_mib": m.uordblks / 2**20, "heap_free_mib": m.fordblks / 2**20, "mmapped_mib": m.hblkhd / 2**20}


def map_sizes(slam: Slam) -> dict[str, float]:
    """The sizes of what `slam` holds that can grow with the recording."""
    m = slam.map
    if m is None:
        return {}
    live = [k for k in m.keyframes if not k.culled]
    feature_bytes = sum(k.features.keypoints.nbytes + k.features.scores.nbytes + k.features.descriptors.nbytes
                        + k.point_ids.nbytes + (k.depth.nbytes if k.depth is not None else 0) for k in live)
    return {"keyframes": len(live), "culled": len(m.keyframes) - len(live), "points": int(m.points.alive.sum()),
            "point_rows": len(m.points), "obs": int(m.obs_alive.sum()), "obs_rows": len(m.obs_alive),
            "keyframe_mib": feature_bytes / 2**20, "database": len(slam._database) if slam._database else 0,
            "loops": sum(lc.accepted for lc in slam.loop_closures), "records": len(slam._records),
            **_revisit(m, live[-1], OLD_KEYFRAMES), **_redundancy(m, live[1:-7])}


def _redundancy(m, kfs) -> dict[str, float]:
    """Culling's measure over the keyframes it may take (not the first, not the newest): per keyframe the share
    of its points seen by three other keyframes, its median and 90th percentile, and the share of points with
    one or two views."""
    shares = [float(np.mean(m.points.n_obs[p] - 1 >= 3)) for p in (m.keyframe_points(k) for k in kfs) if len(p)]
    alive = m.points.alive
    return {"redundant_median": float(np.median(shares)) if shares else 0.0,
            "redundant_p90": float(np.percentile(shares, 90)) if shares else 0.0,
            "points_1_view": float(np.mean(m.points.n_obs[alive] == 1)),
            "points_2_views": float(np.mean(m.points.n_obs[alive] == 2))}


def _revisit(m, kf, older: int) -> dict[str, float]:
    """How the newest keyframe sees the map: its points, the share first seen `older` or more keyframes before it
    (an earlier lap's, if it re-tracks them) and the share seen by three other keyframes (culling's test)."""
    ids = m.keyframe_points(kf)
    if len(ids) == 0:
        return {"kf_points": 0}
    return {"kf_points": len(ids), "old_share": float((m.points.first_kf[ids] <= kf.id - older).mean()),
            "seen_by_3_share": float((m.points.n_obs[ids] - 1 >= 3).mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bag", type=Path)
    p.add_argument("--frontend", default="clear-ir-fast")
    p.add_argument("--mode", default="rgbd")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--every", type=int, default=100, help="frames between samples")
    p.add_argument("--log", type=Path, required=True, help="JSON lines, one per sample")
    p.add_argument("--out", type=Path, default=None, help="the run's outputs (default: beside --log)")
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="SlamConfig fields to override")
    args = p.parse_args()
    if not args.bag.exists():
        raise SystemExit(f"error: {args.bag}: no such recording")
    log = args.log.open("w")
    original, count = Slam.process, [0]

    def process(self, *a, **kw):
        result = original(self, *a, **kw)
        count[0] += 1
        if count[0] % args.every == 0:
            sample = {"frame": count[0], "rss_mib": rss_mib(os.getpid()), **_heap_mib(), **map_sizes(self)}
            log.write(json.dumps(sample) + "\n")
            log.flush()
        return result

    Slam.process = process
    fixed, made = overrides(args.set), slam.config.SlamConfig
    slam.config.SlamConfig = lambda **kw: made(**{**kw, **fixed})  # the run builds its config from this module
    options = RunOptions(frontend=args.frontend, mode=args.mode, max_frames=args.max_frames, serial=True, threads=1)
    report = run_recording(args.bag, args.out or args.log.with_suffix(""), options)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    log.write(json.dumps({"frame": report.frames, "final": True, "peak_mib": peak}) + "\n")
    log.close()
    print(f"{report.frames} frames, peak {peak:.0f} MiB, keyframes {report.keyframes} ({report.keyframes_culled} "
          f"culled), loops {report.loops_accepted}; samples in {args.log}")


if __name__ == "__main__":
    main()
