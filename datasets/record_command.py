"""`slam record OUT.bag`: capture a connected D455 (IR1 + depth at 640×480 and 30 Hz, emitter on, colour with
--color) into a librealsense bag that `slam run` reads later. librealsense's recorder keeps every frame the camera
sends; the count of frames seen here only shows the capture is alive. Ctrl-C (or --seconds) ends it.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from datasets.errors import InputError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="the bag to write (.bag)")
    parser.add_argument("--seconds", type=float, default=None, metavar="S", help="stop after S seconds")
    parser.add_argument("--laser-power", type=float, default=150.0, metavar="MW", help="the emitter's power, 0-360")
    parser.add_argument("--color", action="store_true", help="record the colour stream too")
    parser.add_argument("--force", action="store_true", help="replace OUT if it exists")


def run(args: argparse.Namespace) -> int:
    if args.out.suffix != ".bag":
        raise InputError(f"{args.out}: expected a file name ending in .bag")
    if args.out.exists() and not args.force:
        raise InputError(f"{args.out}: exists (give --force to replace it)")
    if args.seconds is not None and args.seconds <= 0:
        raise InputError(f"--seconds {args.seconds:g}: expected a positive duration")
    from datasets.atomic import atomic_path
    from datasets.live import LiveCamera

    frames, interrupted = 0, False
    with atomic_path(args.out) as tmp:
        with LiveCamera(laser_power=args.laser_power, color=args.color, record_to=tmp) as camera:
            print(f"slam record: recording to {args.out}; Ctrl-C ends it")
            try:
                start = None
                for frame in camera.frames(depth=True, color=args.color):
                    start = frame.t if start is None else start
                    frames += 1
                    if args.seconds is not None and frame.t - start >= args.seconds:
                        break
            except KeyboardInterrupt:
                interrupted = True
    print(f"slam record: {args.out} written{' (Ctrl-C)' if interrupted else ''}; {frames} frames seen while recording")
    return 0
