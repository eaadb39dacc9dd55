"""Simulated vs real IR frames, side by side, with the dot statistics of DESIGN.md measured on both.

Usage: python bench/sim_vs_real.py [--real ../shared/realir] [--out bench/sim_vs_real.png]
Top row: real frames of an office (emitter on, projector off, low exposure, colour). Bottom row: the simulator in a
well-lit office at a similar distance (emitter on, emitter off), the same view in the dark, and its colour frame.
Also prints the statistics of a near wall (0.8 m) in a lit room, the DESIGN.md near-wall reference (~3900 dots,
spacing ~7 px, area ~22 px, contrast ~160). Statistics are per 640×480 of image area, measured at 640 px wide.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from datasets.atomic import atomic_path  # noqa: E402
from datasets.sim.dot_stats import DotStats, measure_dots  # noqa: E402
from datasets.sim.lighting import lighting_preset  # noqa: E402
from datasets.sim.render import Renderer  # noqa: E402
from datasets.sim.rig import d455_rig, look_at  # noqa: E402
from datasets.sim.materials import make_material  # noqa: E402
from datasets.sim.scenes import flat_wall_scene, make_scene, wall_view_pose  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
OVERLAY_ROWS = 40  # the viewer screenshots carry a text overlay at the top


def _real(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise SystemExit(f"cannot read {path}")
    return image.astype(np.uint8)[OVERLAY_ROWS:]


def _width_640(image: np.ndarray) -> np.ndarray:
    return cv2.resize(image, (640, int(round(image.shape[0] * 640 / image.shape[1]))), interpolation=cv2.INTER_AREA)


def _tile(image: np.ndarray, label: str, stats: DotStats | None) -> np.ndarray:
    tile = _width_640(image)
    if tile.ndim == 2:
        tile = cv2.cvtColor(tile, cv2.COLOR_GRAY2BGR)
    canvas = np.zeros((480, 640, 3), np.uint8)
    canvas[:min(480, tile.shape[0])] = tile[:480]
    text = "" if stats is None else (f"{stats.count_per_640x480:.0f} dots  nn {stats.nn_spacing_px:.1f}px  "
                                     f"area {stats.median_area_px:.0f}px  p90 {stats.contrast_p90:.0f}")
    canvas[:54 if text else 30, :] //= 4  # darken a band so the labels stay legible
    for y, line, colour in ((22, label, (0, 255, 255)), (46, text, (0, 255, 0))):
        cv2.putText(canvas, line, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.6, colour, 1, cv2.LINE_AA)
    return canvas


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", type=Path, default=REPO.parent / "shared" / "realir")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "sim_vs_real.png")
    args = parser.parse_args()

    colour = cv2.imread(str(args.real / "office_color_screenshot.jpg"))
    real = [("real: office, emitter on", _real(args.real / "office_ir_emitter_on_screenshot_b.png")),
            ("real: office, projector off", _real(args.real / "office_ir_projector_off_screenshot.png")),
            ("real: office, low exposure", _real(args.real / "office_ir_emitter_on_screenshot_low_exposure.png")),
            ("real: colour", None if colour is None else colour[OVERLAY_ROWS:])]

    rig = d455_rig()
    office = make_scene("office-1")
    target = office.fb_target  # stand 1.4 m in front of the FB target, looking a little past it, as in the real shot
    away = office.drive_area.centre - target[:2]
    away /= np.linalg.norm(away)
    side = np.array([-away[1], away[0]])
    eye = np.array([*(target[:2] + 1.4 * away), 0.4])
    pose = look_at(eye, [*(target[:2] + 0.5 * side), 0.55])
    lit = Renderer(office, rig, lighting_preset("well-lit"), device_seed=1).render(pose, 0)
    dark = Renderer(office, rig, lighting_preset("ell"), device_seed=1).render(pose, 0)
    sim = [("sim: office-1 well-lit, emitter on", lit.ir), ("sim: office-1 well-lit, emitter off", lit.ir_emitter_off),
           ("sim: office-1 in the dark (ell)", dark.ir), ("sim: colour, well-lit", lit.color[..., ::-1])]
    near = Renderer(flat_wall_scene(0.8, make_material("painted-wall", 5)), rig, lighting_preset("well-lit"),
                    device_seed=1).render(wall_view_pose(), 0)
    print(f"{'sim: near wall 0.8 m, well-lit':40s} {measure_dots(near.ir)}")

    rows = []
    for group in (real, sim):
        tiles = []
        for label, image in group:
            if image is None:
                tiles.append(np.zeros((480, 640, 3), np.uint8))
                continue
            stats = measure_dots(_width_640(image)) if image.ndim == 2 else None
            if stats is not None:
                print(f"{label:40s} {stats}")
            tiles.append(_tile(image, label, stats))
        rows.append(np.hstack(tiles))
    with atomic_path(args.out) as tmp:  # the temporary name keeps the .png suffix cv2 needs
        cv2.imwrite(str(tmp), np.vstack(rows))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
