"""Peak memory of writing and streaming RealSense bags: it must not grow with the recording's length.

Writes a 30 s and a 120 s bag of synthetic 640×480 frames at 30 fps (IR1 + depth, optionally colour) per layout and
format, then streams each back through `open_recording(...).frames()`; every write and read runs in its own
subprocess so its ru_maxrss is its own. Prints a Markdown table.

    python bench/bag_memory.py [--seconds 30 120] [--configs realsense-ros/ros1 realsense-ros/ros2 librealsense/ros1]
                               [--color] [--workdir DIR]
"""
from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux reports KiB


def write_bag(path: Path, seconds: float, layout: str, fmt: str, color: bool) -> dict:
    import numpy as np
    from tqdm import tqdm

    from datasets.bag_writer import BagWriter
    from datasets.camera import D455_IR_640, Camera, Rig
    from datasets.frame import Frame

    rig = Rig(ir1=D455_IR_640, color=Camera(640, 480, 380.0, 380.0, 320.0, 240.0) if color else None)
    rng = np.random.default_rng(0)
    ir = rng.integers(0, 256, (480, 640 + 64), dtype=np.uint8)
    depth = rng.integers(300, 6000, (480, 640 + 64), dtype=np.uint16)
    rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    n = int(round(seconds * 30))
    start = time.perf_counter()
    with BagWriter(path, rig, layout=layout, fmt=fmt) as w:
        for i in tqdm(range(n), desc=f"writing {path.name}", unit="frame", leave=False):
            shift = i % 64  # frames differ from one another without costing a random draw each
            w.write(Frame(t=1.0 + i / 30, ir=ir[:, shift:shift + 640], depth=depth[:, shift:shift + 640],
                          color=rgb if color else None, emitter_on=i % 2 == 0, index=i))
    size = sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else path.stat().st_size
    return {"frames": n, "bytes": size, "seconds": time.perf_counter() - start, "peak_rss_mb": _peak_rss_mb()}


def read_bag(path: Path) -> dict:
    from datasets.bag_reader import open_recording

    start = time.perf_counter()
    frames = 0
    checksum = 0
    with open_recording(path) as rec:
        for frame in rec.frames():
            frames += 1
            checksum += int(frame.ir[frame.index % 480, 7]) + (0 if frame.depth is None else int(frame.depth[5, 5]))
    return {"frames": frames, "checksum": checksum, "seconds": time.perf_counter() - start,
            "peak_rss_mb": _peak_rss_mb()}


def baseline() -> dict:
    import datasets.bag_reader  # noqa: F401  (what every read pays before the first frame)
    import datasets.bag_writer  # noqa: F401

    return {"peak_rss_mb": _peak_rss_mb()}


def _child(*args: str) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", *args], cwd=ROOT, capture_output=True, text=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    if proc.returncode != 0:
        raise SystemExit(f"child {' '.join(args)} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, nargs="+", default=[30.0, 120.0])
    parser.add_argument("--configs", nargs="+", default=["realsense-ros/ros1", "realsense-ros/ros2",
                                                         "librealsense/ros1"])
    parser.add_argument("--color", action="store_true", help="also write a 640x480 rgb8 colour stream")
    parser.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()))
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()

    if args.child:
        kind, *rest = args.child
        if kind == "write":
            path, seconds, layout, fmt, color = rest
            result = write_bag(Path(path), float(seconds), layout, fmt, color == "1")
        elif kind == "read":
            result = read_bag(Path(rest[0]))
        else:
            result = baseline()
        print(json.dumps(result))
        return 0

    base = _child("baseline")["peak_rss_mb"]
    rows = []
    for config in args.configs:
        layout, fmt = config.split("/")
        for seconds in args.seconds:
            work = Path(tempfile.mkdtemp(prefix="bag_memory.", dir=args.workdir))
            path = work / (f"bench_{int(seconds)}s.bag" if fmt == "ros1" else f"bench_{int(seconds)}s")
            try:
                w = _child("write", str(path), str(seconds), layout, fmt, "1" if args.color else "0")
                r = _child("read", str(path))
            finally:
                shutil.rmtree(work, ignore_errors=True)
            if r["frames"] != w["frames"]:
                raise SystemExit(f"{config} {seconds:.0f} s: wrote {w['frames']} frames, read {r['frames']}")
            rows.append((config, seconds, w, r))
    streams = "IR1 + depth" + (" + colour" if args.color else "")
    print(f"\nPeak RSS while writing and streaming synthetic 640x480 @ 30 fps bags ({streams}); "
          f"Python + imports alone: {base:.0f} MB\n")
    print("| layout/format | duration | frames | bag size | write peak RSS | read peak RSS | read speed |")
    print("|---|---|---|---|---|---|---|")
    for config, seconds, w, r in rows:
        print(f"| {config} | {seconds:.0f} s | {w['frames']} | {w['bytes'] / 1e9:.2f} GB | "
              f"{w['peak_rss_mb']:.0f} MB | {r['peak_rss_mb']:.0f} MB | {r['frames'] / r['seconds']:.0f} fps |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
