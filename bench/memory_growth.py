"""Peak memory of `slam run` against the recording's length: it must stay flat (issue 26: a 10-minute recording
within 10 % of a 1-minute one).

Each run is a child `python -m slam.cli run BAG --max-frames N` process; its peak RSS is the kernel's (ru_maxrss from
wait4), and its resident set is sampled from /proc/PID/status every --interval seconds, so growth shows over the run
and not only at its end. Every N of --frames runs the same bag cut there (a looped lap: bench/looped_recording.py).
Prints a Markdown table; the samples go to OUT/memory.json, where the runs of earlier calls into the same OUT stay
(so the lengths can be run one call at a time).

    python -m bench.memory_growth BAG --frames 300 3036 --modes mono rgbd --frontend clear-ir-fast --out DIR
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from datasets.atomic import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class MemoryRun:
    """One child run: its peak RSS, the sampled (seconds, RSS MiB) curve and what its report says it built."""

    mode: str
    frames: int
    peak_mib: float
    samples: list[tuple[float, float]] = field(default_factory=list)
    keyframes: int = 0
    map_points: int = 0
    wall_fps: float | None = None

    def growth_per_100_frames(self) -> float:
        """MiB per 100 frames between 10 % and 90 % of the run's time, the frames taken as evenly spread over it:
        the growth while tracking, without the model loading before it or the final bundle adjustment after."""
        return (self.rss_at(0.9) - self.rss_at(0.1)) / (0.8 * self.frames) * 100.0

    def rss_at(self, share: float) -> float:
        """RSS at `share` of the run's sampled time (MiB)."""
        s = np.array(self.samples)
        return float(np.interp(share * s[-1, 0], s[:, 0], s[:, 1]))


def rss_mib(pid: int) -> float | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    line = next((l for l in text.splitlines() if l.startswith("VmRSS:")), None)
    return int(line.split()[1]) / 1024.0 if line else None


def measure(bag: Path, out: Path, mode: str, frames: int, frontend: str, interval: float,
            extra: list[str]) -> MemoryRun:
    """Run `slam run` on the first `frames` frames of `bag` in a child and watch its memory."""
    run_dir = out / f"{mode}_{frames}"
    cmd = [sys.executable, "-m", "slam.cli", "run", str(bag), "--frontend", frontend, "--mode", mode,
           "--max-frames", str(frames), "--out", str(run_dir), "--force", *extra]
    log = (out / f"{mode}_{frames}.log").open("w")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    start, samples = time.monotonic(), []
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        rss = rss_mib(proc.pid)
        if rss is not None:
            samples.append((time.monotonic() - start, rss))
        time.sleep(interval)
    proc.returncode = os.waitstatus_to_exitcode(status)
    log.close()
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} exited {proc.returncode}; see {log.name}")
    report = json.loads((run_dir / "report.json").read_text())
    return MemoryRun(mode, report["frames"], usage.ru_maxrss / 1024.0, samples, report["keyframes"],
                     report["map_points"], report.get("wall_fps"))


def table(runs: list[MemoryRun]) -> str:
    """Per mode, each length's peak against the shortest's, and the RSS curve at 10 / 50 / 90 % of the run."""
    rows = ["| mode | frames | peak RSS MiB | vs shortest | RSS at 10 / 50 / 90 % of the run | MiB per 100 frames "
            "| keyframes | map points | wall fps |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for mode in dict.fromkeys(r.mode for r in runs):
        mine = sorted((r for r in runs if r.mode == mode), key=lambda r: r.frames)
        for r in mine:
            curve = " / ".join(f"{r.rss_at(s):.0f}" for s in (0.1, 0.5, 0.9))
            fps = "-" if r.wall_fps is None else f"{r.wall_fps:.2f}"
            rows.append(f"| {mode} | {r.frames} | {r.peak_mib:.0f} | {r.peak_mib / mine[0].peak_mib - 1:+.1%} | "
                        f"{curve} | {r.growth_per_100_frames():+.1f} | {r.keyframes} | {r.map_points} | {fps} |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--frames", type=int, nargs="+", default=[300, 3036], help="run lengths (frames from the start)")
    parser.add_argument("--modes", nargs="+", choices=("mono", "rgbd"), default=["mono", "rgbd"])
    parser.add_argument("--frontend", default="clear-ir-fast")
    parser.add_argument("--interval", type=float, default=1.0, help="seconds between RSS samples")
    parser.add_argument("--out", type=Path, required=True, help="folder for the runs' outputs and memory.json")
    parser.add_argument("--run-args", default="", help="further `slam run` flags, in one quoted string")
    args = parser.parse_args()
    if not args.bag.exists():
        raise SystemExit(f"error: {args.bag}: no such recording")
    if any(n < 1 for n in args.frames):
        raise SystemExit(f"error: --frames {args.frames}: every length must be at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    extra = shlex.split(args.run_args)
    record = args.out / "memory.json"  # runs of earlier calls into the same --out stay in the table
    runs = [MemoryRun(**r) for r in json.loads(record.read_text())] if record.is_file() else []
    for mode in args.modes:
        for n in args.frames:
            run = measure(args.bag, args.out, mode, n, args.frontend, args.interval, extra)
            runs = [r for r in runs if (r.mode, r.frames) != (run.mode, run.frames)] + [run]
            atomic_write_text(record, json.dumps([asdict(r) for r in runs], indent=1) + "\n")
            print(f"{mode} {n} frames: peak {run.peak_mib:.0f} MiB", file=sys.stderr, flush=True)
    print(table(runs))


if __name__ == "__main__":
    main()
