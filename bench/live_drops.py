"""How many camera frames `slam run --live` drops when the run is slower than the camera.

The bundled sample's 60 frames are written as a librealsense bag stamped at the camera's 30 Hz (2 s), then played
through pyrealsense2's playback device in real time into the live path (datasets/live.py, one-frameset queue) and a
whole SLAM run, per frontend and mode. Prints a Markdown table: frames processed, dropped, and the run's frame rate.

    OPENBLAS_NUM_THREADS=1 python -m bench.live_drops [--frontends clear-ir raw-ir] [--modes rgbd mono]
"""
from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample" / "test-office_sq1_ell" / "seq.bag"
CAMERA_FPS = 30.0


def camera_bag(path: Path) -> int:
    from datasets.bag_reader import open_recording
    from datasets.bag_writer import BagWriter
    from datasets.layouts import LIBREALSENSE

    with open_recording(SAMPLE) as rec:
        frames = list(rec.frames(color=False, ir2=False))
        with BagWriter(path, rec.rig, layout=LIBREALSENSE, fps=CAMERA_FPS, streams=["ir", "depth"]) as writer:
            for i, frame in enumerate(frames):
                writer.write(replace(frame, t=frames[0].t + i / CAMERA_FPS))
    return len(frames)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frontends", nargs="+", default=["clear-ir", "raw-ir"])
    parser.add_argument("--modes", nargs="+", default=["rgbd", "mono"])
    args = parser.parse_args()
    from datasets.live import LiveCamera
    from slam.pipeline import run_recording
    from slam.run_options import RunOptions

    rows = ["| frontend | mode | frames processed | dropped | processed per s |", "| --- | --- | --- | --- | --- |"]
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "camera.bag"
        n = camera_bag(bag)
        for frontend in args.frontends:
            for mode in args.modes:
                out = Path(tmp) / f"{frontend}_{mode}"
                report = run_recording(Path("camera"), out, RunOptions(frontend=frontend, mode=mode),
                                       source=LiveCamera(playback=bag), leave_progress=False)
                rate = report.frames / (n / CAMERA_FPS)
                rows.append(f"| {frontend} | {mode} | {report.frames} of {n} | {report.frames_dropped} | {rate:.1f} |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
