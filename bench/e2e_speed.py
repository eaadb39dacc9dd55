"""End-to-end speed of `slam run` (issue 26: 10 frames a second of wall time with clear-ir-fast on a 30 Hz recording
at 320×240): wall frames per second from each run's report, with the stages' median ms beside it, so a figure
taken on a loaded machine says which stage the load slowed, and the process's CPU time a frame (user + system,
every thread: what the run costs whatever else shares the cores; on an idle machine of C cores the wall rate lies
between 1000 / that and C × 1000 / that frames a second, as the stages overlap).

Every frontend runs on every recording in turn, as `slam run BAG --frontend NAME` would (threaded stages, the mode
the recording allows, the frontend's own image scale), with its models built once. Prints a Markdown table.

    python -m bench.e2e_speed SEQ.bag [SEQ.bag ...] [--frontends clear-ir-fast clear-ir] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import resource
import tempfile
from pathlib import Path

STAGES = ("read", "preprocess", "extract", "tracker", "track_total", "slam/mapping", "slam/mapping_wait",
          "queue_wait/track")


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def row(name: str, report: dict, cpu_ms: float) -> str:
    """One run's line: frames, mode, wall fps, CPU ms a frame, the stages' medians and its ATE."""
    lat = report["latency_ms"]
    stages = " | ".join(f"{lat[s]['median']:.1f}" if s in lat else "-" for s in STAGES)
    acc = report.get("accuracy")
    ate = f"{acc['ate_rmse']:.3f}" if acc else "-"
    return (f"| {name} | {report['frontend']} | {report['mode']} | {report['frames']} | {report['wall_fps']:.2f} | "
            f"{cpu_ms:.0f} | {stages} | {ate} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bags", type=Path, nargs="+")
    parser.add_argument("--frontends", nargs="+", default=["clear-ir-fast"])
    parser.add_argument("--mode", choices=("auto", "mono", "rgbd"), default="auto", help="as slam run's (default auto)")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (slam run's default: 2)")
    parser.add_argument("--max-frames", type=int, help="stop each run after N frames (default: every frame)")
    parser.add_argument("--out", type=Path, help="keep the runs' outputs here (default: a scratch folder)")
    args = parser.parse_args()
    from datasets.errors import InputError
    from denoise.registry import make_denoiser
    from slam.frontends import FRONTENDS
    from slam.pipeline import run_recording
    from slam.run_options import RunOptions

    unknown = [f for f in args.frontends if f not in FRONTENDS]
    if unknown:
        raise SystemExit(f"error: --frontends: unknown {', '.join(unknown)}")
    print("| recording | frontend | mode | frames | wall fps | CPU ms a frame | " + " | ".join(f"{s} ms" for s in STAGES)
          + " | ATE m |")
    print("| --- | --- | --- | --- | --- | --- | " + " | ".join("---" for _ in STAGES) + " | --- |", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        for frontend in args.frontends:
            denoiser = make_denoiser(FRONTENDS[frontend].denoiser)
            for bag in args.bags:
                name = bag.parent.name if bag.name == "seq.bag" else bag.stem
                run_dir = out / f"{name}_{frontend}"
                start = cpu_s()
                try:
                    options = RunOptions(frontend=frontend, mode=args.mode, threads=args.threads,
                                         max_frames=args.max_frames)
                    report = run_recording(bag, run_dir, options, denoiser=denoiser, leave_progress=False)
                except InputError as err:
                    raise SystemExit(f"error: {err}") from None
                cpu_ms = (cpu_s() - start) * 1e3 / report.frames  # set-up and outputs included: a few frames' worth
                print(row(name, json.loads((run_dir / "report.json").read_text()), cpu_ms), flush=True)


if __name__ == "__main__":
    main()
