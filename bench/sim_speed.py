"""Time the simulator: all streams of one 640×480 frame (IR on/off, clean, dot mask, colour, depth, markers).

Usage: python bench/sim_speed.py [--scene office-1] [--lighting ell] [--frames 8] [--ir2]
Prints the median wall time and process CPU time per frame over a short lap around the drive area.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from datasets.sim.lighting import lighting_preset  # noqa: E402
from datasets.sim.render import Renderer  # noqa: E402
from datasets.sim.rig import d455_rig, look_at  # noqa: E402
from datasets.sim.scenes import make_scene  # noqa: E402


def lap_poses(scene, n: int, height: float = 0.45) -> list[np.ndarray]:
    """Poses on a circle inside the drive area, looking outward (so every frame sees walls and furniture)."""
    centre, half = scene.drive_area.centre, scene.drive_area.half_side
    poses = []
    for k in range(n):
        a = 2 * np.pi * k / n
        eye = [centre[0] + 0.6 * half * np.cos(a), centre[1] + 0.6 * half * np.sin(a), height]
        target = [centre[0] + 3 * np.cos(a + 0.4), centre[1] + 3 * np.sin(a + 0.4), height + 0.1]
        poses.append(look_at(eye, target))
    return poses


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="office-1")
    parser.add_argument("--lighting", default="ell")
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--ir2", action="store_true", help="also render IR2")
    args = parser.parse_args()
    scene = make_scene(args.scene)
    renderer = Renderer(scene, d455_rig(), lighting_preset(args.lighting), device_seed=1)
    poses = lap_poses(scene, args.frames)
    renderer.render(poses[0], 0, with_ir2=args.ir2)  # warm-up: first-touch memory, cv2 thread pool
    wall, cpu = [], []
    for k, pose in enumerate(poses):
        w0, c0 = time.perf_counter(), time.process_time()
        renderer.render(pose, k, with_ir2=args.ir2)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    load = os.getloadavg()[0]
    print(f"scene {args.scene}, lighting {args.lighting}, {len(scene.primitives)} primitives, "
          f"{args.frames} frames at {renderer.rig.ir1.width}×{renderer.rig.ir1.height}{' + IR2' if args.ir2 else ''}")
    print(f"median wall {np.median(wall):.3f} s/frame (min {np.min(wall):.3f}), "
          f"median CPU {np.median(cpu):.3f} s/frame, load average {load:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
