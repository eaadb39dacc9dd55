"""The training loss curve as a PNG, drawn with OpenCV (no plotting library needed on a training machine)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from datasets.atomic import atomic_write_bytes

WIDTH, HEIGHT, MARGIN = 800, 480, 60
COLOURS = {"train": (200, 110, 30), "val": (30, 130, 240)}  # BGR: blue, orange


def draw_loss_curve(epochs: list[int], curves: dict[str, list[float]], title: str) -> np.ndarray:
    """H×W×3 BGR image: one polyline per curve against the epoch, with axis ticks and a legend."""
    image = np.full((HEIGHT, WIDTH, 3), 255, np.uint8)
    values = np.array([v for vs in curves.values() for v in vs if np.isfinite(v)] or [0.0, 1.0])
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    e0, e1 = min(epochs, default=0), max(max(epochs, default=1), min(epochs, default=0) + 1)

    def xy(epoch: float, value: float) -> tuple[int, int]:
        x = MARGIN + (epoch - e0) / (e1 - e0) * (WIDTH - 2 * MARGIN)
        y = HEIGHT - MARGIN - (value - lo) / (hi - lo) * (HEIGHT - 2 * MARGIN)
        return int(round(x)), int(round(y))

    cv2.rectangle(image, (MARGIN, MARGIN), (WIDTH - MARGIN, HEIGHT - MARGIN), (0, 0, 0), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for i in range(5):
        v = lo + (hi - lo) * i / 4
        _, y = xy(e0, v)
        cv2.putText(image, f"{v:.3g}", (4, y + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for e in np.unique(np.linspace(e0, e1, min(6, e1 - e0 + 1)).round().astype(int)):
        x, _ = xy(e, lo)
        cv2.putText(image, str(e), (x - 6, HEIGHT - MARGIN + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, "epoch", (WIDTH // 2 - 20, HEIGHT - 12), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, title, (MARGIN, MARGIN - 20), font, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (name, vs) in enumerate(curves.items()):
        colour = COLOURS.get(name, (0, 0, 0))
        points = np.array([xy(e, v) for e, v in zip(epochs, vs) if np.isfinite(v)], np.int32)
        if len(points):
            cv2.polylines(image, [points.reshape(-1, 1, 2)], False, colour, 2, cv2.LINE_AA)
            for p in points:
                cv2.circle(image, tuple(int(c) for c in p), 3, colour, -1, cv2.LINE_AA)
        cv2.putText(image, name, (WIDTH - MARGIN - 60, MARGIN + 20 + 18 * k), font, 0.5, colour, 2, cv2.LINE_AA)
    return image


def write_loss_curve(path: str | Path, epochs: list[int], curves: dict[str, list[float]], title: str) -> None:
    ok, png = cv2.imencode(".png", draw_loss_curve(epochs, curves, title))
    assert ok
    atomic_write_bytes(path, png.tobytes())
