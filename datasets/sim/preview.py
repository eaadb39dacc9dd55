"""A contact sheet for a person to look at a simulated sequence: rows of IR, clean target, colour and depth."""
from __future__ import annotations

import cv2
import numpy as np

TILE_W, TILE_H = 320, 240


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def _grey_tile(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(cv2.resize(image, (TILE_W, TILE_H), interpolation=cv2.INTER_AREA), cv2.COLOR_GRAY2BGR)


def depth_to_bgr(depth_mm: np.ndarray, max_mm: float = 6000.0) -> np.ndarray:
    """Colourise uint16 millimetre depth (invalid = 0 shown black)."""
    d = np.clip(depth_mm.astype(np.float32) / max_mm, 0, 1)
    bgr = cv2.applyColorMap((255 * (1 - d)).astype(np.uint8), cv2.COLORMAP_TURBO)
    bgr[depth_mm == 0] = 0
    return bgr


def contact_sheet(rows: list[dict]) -> np.ndarray:
    """rows: dicts with 'label', 'ir', 'clean', 'color' (RGB), 'depth' → one BGR image, four columns per row."""
    out = []
    for r in rows:
        tiles = [
            _label(_grey_tile(r["ir"]), f"IR1 {r['label']}"),
            _label(_grey_tile(r["clean"]), "clean target"),
            _label(cv2.resize(cv2.cvtColor(r["color"], cv2.COLOR_RGB2BGR), (TILE_W, TILE_H)), "colour"),
            _label(cv2.resize(depth_to_bgr(r["depth"]), (TILE_W, TILE_H), interpolation=cv2.INTER_NEAREST), "depth"),
        ]
        out.append(np.hstack(tiles))
    return np.vstack(out)
