"""`slam sim`: render a simulated D455 sequence (FB, SQ1, SQ2, or the paper's) into a bag with ground truth and a
preview sheet.

Into --out: seq.bag (ROS1; a seq/ folder for --format ros2), groundtruth.tum (T_world_cam of IR1), preview.png (IR,
clean target, colour, depth at a few times), meta.json, and truth/ (clean targets, dot masks, emitter-off frames,
markers in view: for training and scoring only, never read by `slam run`). Ctrl-C stops rendering and keeps a valid
bag of the frames rendered so far.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from datasets.atomic import atomic_path, atomic_write_text
from datasets.bag_writer import BagWriter
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.layouts import LIBREALSENSE, REALSENSE_ROS
from datasets.sim.laps import laps_trajectory
from datasets.sim.lighting import PRESETS, lighting_preset
from datasets.sim.paper_sequences import PAPER_NAMES, paper_trajectory
from datasets.sim.preview import contact_sheet
from datasets.sim.render import Renderer
from datasets.sim.rig import d455_rig
from datasets.sim.scenes import SCENE_NAMES, TEST_SCENES, make_scene
from datasets.sim.trajectories import SEQUENCES, RobotMotion, decimate, make_trajectory
from datasets.sim.truth import FrameTruth, MarkerInView, TruthWriter
from datasets.trajectory import Trajectory, write_tum

T0 = 1_700_000_000.0  # first timestamp (s): recordings carry wall-clock stamps
PREVIEW_ROWS = 4


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="office-1", choices=SCENE_NAMES, metavar="NAME",
                   help=f"room to render; reserved test scenes: {', '.join(TEST_SCENES)}")
    p.add_argument("--seq", default="sq1", choices=SEQUENCES + PAPER_NAMES, metavar="SEQ",
                   help="fb: toward an object and back; sq1/sq2: one/two square laps in the drive area; "
                        "paper-fb/paper-sq1/paper-sq2: the paper's recordings (30 Hz; duration, path, speed and peak "
                        "yaw rate of its ELL or LL run, as --light; add -ell or -ll to pin one), placed on the room's "
                        "free floor; see docs/simulator-paper-sequences.md")
    p.add_argument("--light", default="ell", choices=list(PRESETS), help="room lighting")
    p.add_argument("--color-light", default=None, choices=list(PRESETS),
                   help="paired capture for training: render the colour stream under this lighting instead (the same "
                        "poses recorded again with the room lights on); default: --light")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--layout", default=REALSENSE_ROS, choices=[REALSENSE_ROS, LIBREALSENSE], help="bag topic layout")
    p.add_argument("--format", dest="fmt", default="ros1", choices=["ros1", "ros2"], help="ROS1 .bag or ROS2 (mcap)")
    p.add_argument("--seed", type=int, default=0, help="device (dot pattern), noise and vibration seed")
    p.add_argument("--decimate", type=int, default=1, metavar="K", help="keep every K-th frame (30 fps / K)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="stop after N frames")
    p.add_argument("--laser-power", type=float, default=150.0, help="emitter power 0–360 (D455 default 150)")
    p.add_argument("--emitter", default="on", choices=["on", "alternating"],
                   help="'alternating' is the D4xx emitter_on_off mode: even frames lit, odd frames dark")
    p.add_argument("--no-color", action="store_true", help="leave the colour stream out of the bag (smaller)")
    p.add_argument("--compression", default="none", choices=["none", "bz2", "lz4"],
                   help="ROS1 chunk compression (realsense-ros layout only; librealsense players need 'none')")
    p.add_argument("--speed", type=float, default=None,
                   help=f"robot cruise speed (m/s) for fb/sq1/sq2, default {RobotMotion.speed:g}; paper sequences "
                        "drive at the paper's")
    p.add_argument("--laps", type=int, default=None, metavar="N",
                   help="with --seq sq1: drive N laps in one run, each its own (seeded by --seed) lane, up to 0.3 m "
                        "inside sq1's, and cruise speed, --speed ±25 %%, from a seeded start point: a long drive in "
                        "one room whose laps differ")
    p.add_argument("--height", type=float, default=0.45, help="camera height above the floor (m)")
    p.add_argument("--depth-noise", type=float, default=1.0, metavar="X",
                   help="scale of the depth's stereo matching error (its σz grows as z²; 1: the D455-like default)")


def _check(args: argparse.Namespace) -> None:
    if args.decimate < 1:
        raise InputError(f"--decimate must be >= 1, got {args.decimate}")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be >= 1, got {args.max_frames}")
    if not 0.3 <= args.height <= 0.6:
        raise InputError(f"--height {args.height} m: the ground robot carries the camera 0.3–0.6 m high")
    if args.seq in PAPER_NAMES and args.speed is not None:
        raise InputError(f"--speed does not apply to --seq {args.seq}: it drives at the paper's recorded speeds")
    if args.laps is not None and (args.laps < 1 or args.seq != "sq1"):
        raise InputError(f"--laps {args.laps}: give N >= 1 laps, with --seq sq1 (got --seq {args.seq})")
    if not 0 <= args.depth_noise <= 10:
        raise InputError(f"--depth-noise {args.depth_noise}: expected a scale in [0, 10]")
    if args.speed is not None and not 0.1 <= args.speed <= 1.0:
        raise InputError(f"--speed {args.speed} m/s is outside 0.1–1.0")
    if args.compression != "none" and (args.layout != REALSENSE_ROS or args.fmt != "ros1"):
        raise InputError("--compression needs --layout realsense-ros --format ros1 (librealsense reads no compressed chunks)")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} exists and is not a folder")


def run(args: argparse.Namespace) -> int:
    _check(args)
    scene = make_scene(args.scene)
    lighting = lighting_preset(args.light, args.laser_power)
    sim_rig = d455_rig(depth_noise=args.depth_noise)
    motion = RobotMotion(speed=RobotMotion.speed if args.speed is None else args.speed, camera_height=args.height)
    paper = None
    if args.seq in PAPER_NAMES:
        paper = paper_trajectory(args.seq, args.light, scene, args.height, t0=T0)
        traj = paper.trajectory
    elif args.laps is not None:
        traj = laps_trajectory(scene.drive_area.centre, scene.drive_area.half_side, args.laps, motion, seed=args.seed,
                               t0=T0)
    else:
        traj = make_trajectory(args.seq, scene.drive_area.centre, scene.drive_area.half_side, scene.fb_target,
                               motion, seed=args.seed, t0=T0)
    traj = decimate(traj, args.decimate)
    if args.max_frames is not None:
        traj = Trajectory(traj.t[: args.max_frames], traj.poses[: args.max_frames])
    fps = motion.fps / args.decimate
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / ("seq.bag" if args.fmt == "ros1" else "seq")
    renderer = Renderer(scene, sim_rig, lighting, device_seed=args.seed, ae_smoothing=0.5)
    paired = None
    if args.color_light and args.color_light != args.light:
        paired_light = lighting_preset(args.color_light)
        paired = Renderer(scene, sim_rig, paired_light, device_seed=args.seed, ae_smoothing=0.5)

    preview_at = set(np.linspace(0, len(traj) - 1, PREVIEW_ROWS).round().astype(int).tolist())
    preview_rows, render_s, done = [], [], 0
    interrupted = False
    streams = ["ir", "depth"] + ([] if args.no_color else ["color"])
    compression = None if args.compression == "none" else args.compression
    with BagWriter(bag_path, sim_rig.rig(), layout=args.layout, fmt=args.fmt, fps=fps, streams=streams,
                   laser_power=args.laser_power, compression=compression) as bag, TruthWriter(out / "truth") as truth:
        bar = tqdm(range(len(traj)), desc=f"sim {args.scene} {args.seq} {args.light}", unit="frame",
                   disable=None, file=sys.stderr)
        try:
            for i in bar:
                t0 = time.perf_counter()
                sim = renderer.render(traj.poses[i], frame_seed=i)
                if paired is not None:
                    sim.color = paired.render_color(traj.poses[i], i, paired.lighting)
                render_s.append(time.perf_counter() - t0)
                emitter_on = args.emitter == "on" or i % 2 == 0
                ir = sim.ir if emitter_on else sim.ir_emitter_off
                frame = Frame(t=float(traj.t[i]), ir=ir, depth=sim.depth, color=sim.color, emitter_on=emitter_on,
                              index=i)
                bag.write(frame, metadata={"Actual Exposure": round(sim.ir_exposure.exposure_s * 1e6),
                                           "Gain Level": round(16 * sim.ir_exposure.gain)})
                bag.write_ground_truth(frame.t, traj.poses[i])
                truth.write(FrameTruth(i, frame.t, sim.clean, sim.dot_mask & emitter_on, sim.ir_emitter_off,
                                       [MarkerInView(m, c) for m, c in sim.markers], sim.clean_nir))
                if i in preview_at:
                    preview_rows.append({"label": f"t={frame.t - T0:.1f}s", "ir": ir, "clean": sim.clean,
                                         "color": sim.color, "depth": sim.depth})
                done = i + 1
                bar.set_postfix(render=f"{render_s[-1]:.2f}s", markers=len(sim.markers))
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
    gt = Trajectory(traj.t[:done], traj.poses[:done])
    write_tum(out / "groundtruth.tum", gt)
    if preview_rows:
        with atomic_path(out / "preview.png") as tmp:
            cv2.imwrite(str(tmp), contact_sheet(preview_rows))
    meta = {
        "scene": args.scene, "seq": args.seq, "laps": args.laps, "light": args.light, "color_light": args.color_light or args.light, "seed": args.seed, "fps": fps,
        "frames": done, "layout": args.layout, "format": args.fmt, "bag": bag_path.name,
        "emitter": args.emitter, "laser_power": args.laser_power, "height": args.height,
        "depth_noise": args.depth_noise,
        "speed": paper.target.speed_mps if paper else motion.speed,
        "paper_recording": paper.target.name if paper else None,
        "render_s_median": float(np.median(render_s)) if render_s else None, "interrupted": interrupted,
    }
    atomic_write_text(out / "meta.json", json.dumps(meta, indent=2) + "\n")
    print(f"wrote {done} frames to {bag_path} ({'interrupted, ' if interrupted else ''}"
          f"median render {meta['render_s_median'] or 0:.2f} s/frame); ground truth {out / 'groundtruth.tum'}, "
          f"preview {out / 'preview.png'}")
    return 130 if interrupted else 0
