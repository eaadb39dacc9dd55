"""The simulator's paper sequences against the real recordings: the figures measured on the generated poses.

Usage: python -m bench.paper_sequences [--scene test-lab] [--rooms all|none] [--plot FILE.png]
Prints markdown tables (docs/simulator-paper-sequences.md): target vs generated duration, path, speed while moving,
peak yaw rate and frames; the shapes (extent, longest straight, median turn rate); and, with --rooms all, the
smallest clearance of each path in every room, or where it does not fit. --plot draws the paths over the room's
floor plan, seen from above.
"""
from __future__ import annotations

import argparse
import re
import time

import cv2
import numpy as np

from datasets.errors import InputError
from datasets.sim.free_floor import free_floor
from datasets.sim.paper_sequences import MOVING_MPS, TARGETS, PaperSequence, PaperTarget, paper_trajectory
from datasets.sim.scenes import SCENE_NAMES, make_scene
from datasets.trajectory import Trajectory

ORDER = [(seq, light) for light in ("ell", "ll") for seq in ("fb", "sq1", "sq2")]  # DESIGN.md's column order
TURNING_DPS = 2.0  # "while turning": yaw rate above this
STRAIGHT_DPS = 0.5  # "straight": yaw rate below this


def measure(traj: Trajectory) -> dict[str, float]:
    """The DESIGN table's figures, and shape figures, of a trajectory."""
    xy = traj.positions[:, :2]
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    speed = step / np.diff(traj.t)
    forward = traj.poses[:, :2, 2]
    yaw = np.unwrap(np.arctan2(forward[:, 1], forward[:, 0]))
    rate = np.degrees(np.abs(np.diff(yaw)) / np.diff(traj.t))
    moving = speed > MOVING_MPS
    straight, longest = 0.0, 0.0
    for d, ok in zip(step, moving & (rate < STRAIGHT_DPS)):
        straight = straight + d if ok else 0.0
        longest = max(longest, straight)
    turning = moving & (rate > TURNING_DPS)
    return {
        "duration": float(traj.t[-1] - traj.t[0]), "path": float(step.sum()), "speed": float(speed[moving].mean()),
        "peak_yaw": float(rate.max()), "frames": len(traj), "straight": longest,
        "median_turn": float(np.median(rate[turning])) if turning.any() else 0.0,
    }


def runs(room: str) -> list[tuple[PaperTarget, PaperSequence | InputError]]:
    """Every paper sequence placed in `room`, in DESIGN's order, or the error that says it does not fit."""
    scene, out = make_scene(room), []
    for key in ORDER:
        target = TARGETS[key]
        try:
            out.append((target, paper_trajectory(target.name, target.light, scene)))
        except InputError as e:
            out.append((target, e))
    return out


def figures_table(placed: list) -> str:
    rows = ["| sequence | duration s | path m | speed while moving m/s | peak yaw rate °/s | frames |",
            "|---|---|---|---|---|---|"]
    for target, run in placed:
        if isinstance(run, InputError):
            rows.append(f"| {target.name} | does not fit | | | | |")
            continue
        m = measure(run.trajectory)
        rows.append(f"| {target.name} | {target.duration_s:g} / {m['duration']:.1f} | {target.path_m:g} / "
                    f"{m['path']:.2f} | {target.speed_mps:g} / {m['speed']:.3f} | {target.peak_yaw_dps:g} / "
                    f"{m['peak_yaw']:.1f} | {target.frames} / {m['frames']} |")
    return "\n".join(rows)


def shapes_table(placed: list) -> str:
    rows = ["| sequence | extent m | longest straight m | median yaw rate while turning °/s |", "|---|---|---|---|"]
    for target, run in placed:
        if isinstance(run, InputError):
            rows.append(f"| {target.name} | does not fit | | |")
            continue
        m = measure(run.trajectory)
        straight = f"{target.out_m:g} out, {target.path_m - target.out_m:.1f} back" if target.seq == "fb" \
            else f"{m['straight']:.2f}"
        rows.append(f"| {target.name} | {run.extent_m[0]:.2f} × {run.extent_m[1]:.2f} | {straight} | "
                    f"{m['median_turn']:.1f} |")
    return "\n".join(rows)


def rooms_table() -> str:
    names = [TARGETS[key].name for key in ORDER]
    rows = ["| room | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for room in SCENE_NAMES:
        floor, cells = free_floor(make_scene(room)), []
        for target, run in runs(room):
            if isinstance(run, InputError):
                best = re.search(r"passes ([\d.]+) m", str(run))
                cells.append(f"does not fit (best {best.group(1) if best else '?'})")
                continue
            clearance = floor.clearance(run.trajectory.positions[:, :2]).min()
            long_side, wide = run.extent_m
            squarer = target.laps and long_side < 1.5 * wide
            cells.append(f"{clearance:.2f}" + (f" ({long_side:.1f} × {wide:.1f})" if squarer else ""))
        rows.append(f"| {room} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def plot(room: str, path: str, px_per_m: float = 60.0) -> None:
    """One panel per sequence: the floor, obstacle footprints (grey) and the path (start green, end red)."""
    floor = free_floor(make_scene(room))
    size = np.ceil((floor.hi - floor.lo) * px_per_m).astype(int)

    def px(xy: np.ndarray) -> np.ndarray:  # image rows grow downward: flip y
        return np.round(np.column_stack([xy[:, 0] - floor.lo[0], floor.hi[1] - xy[:, 1]]) * px_per_m).astype(np.int32)

    panels = []
    for target, run in runs(room):
        img = np.full((size[1], size[0], 3), 255, np.uint8)
        for x0, y0, x1, y1 in floor.footprints:
            a, b = px(np.array([[x0, y1], [x1, y0]]))
            cv2.rectangle(img, tuple(map(int, a)), tuple(map(int, b)), (150, 150, 150), -1)
        if isinstance(run, InputError):
            cv2.putText(img, "does not fit", (10, size[1] // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 200), 2)
        else:
            xy = px(run.trajectory.positions[:, :2])
            cv2.polylines(img, [xy], False, (180, 60, 20), 2, cv2.LINE_AA)
            cv2.circle(img, tuple(map(int, xy[0])), 6, (40, 160, 40), -1)
            cv2.circle(img, tuple(map(int, xy[-1])), 4, (40, 40, 200), -1)
        cv2.putText(img, target.name, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
        panels.append(cv2.copyMakeBorder(img, 4, 4, 4, 4, cv2.BORDER_CONSTANT, value=(0, 0, 0)))
    cv2.imwrite(path, np.vstack([np.hstack(panels[:3]), np.hstack(panels[3:])]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="test-lab", choices=SCENE_NAMES, help="room for the figures and shapes")
    parser.add_argument("--rooms", default="all", choices=["all", "none"], help="also try every room")
    parser.add_argument("--plot", default=None, metavar="FILE.png", help="draw the paths in --scene from above")
    args = parser.parse_args()
    t0 = time.perf_counter()
    print(f"Target (the real recording) / generated, in {args.scene}:\n")
    placed = runs(args.scene)
    print(figures_table(placed))
    print(f"\nShapes, in {args.scene}:\n")
    print(shapes_table(placed))
    if args.rooms == "all":
        print("\nSmallest clearance (m) to a wall or obstacle in each room (lap extent where the room made it "
              "squarer than 5:3):\n")
        print(rooms_table())
    if args.plot:
        plot(args.scene, args.plot)
        print(f"\npaths drawn in {args.plot}")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
