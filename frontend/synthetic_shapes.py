"""Synthetic shapes with known corners, the MagicPoint pre-training set of SuperPoint (DeTone et al. 2018, Sec. 4).

Each image holds one kind of primitive on a smooth random background; the label is the list of its visible
corners (vertices, junctions, line ends). Ellipses and noise images have none: they teach the detector what is
not a corner. Rendering uses cv2 with 1/16-pixel vertex precision.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

SHAPES = ("lines", "polygon", "star", "checkerboard", "cube", "ellipses", "noise")
_SHIFT = 4  # cv2 fixed-point bits for sub-pixel vertices
_MIN_CONTRAST = 50  # grey levels between a shape and whatever it lies on


@dataclass
class SyntheticImage:
    image: np.ndarray  # H×W uint8
    corners: np.ndarray  # N×2 float32 (x, y) pixels
    shape: str


def _fixed(points: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(points) * (1 << _SHIFT)).astype(np.int32)


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Smooth low-frequency grey background: a few random levels upsampled and blurred."""
    coarse = rng.uniform(0, 255, (rng.integers(2, 6), rng.integers(2, 6))).astype(np.float32)
    level = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    spread = rng.uniform(0.1, 0.5)
    base = rng.uniform(40, 215)
    return np.clip(base + spread * (level - 127.5), 0, 255).astype(np.float32)


def _contrasting(rng: np.random.Generator, *levels: float) -> float:
    """A grey level at least _MIN_CONTRAST away from every given level (falls back to the farthest extreme)."""
    candidates = rng.uniform(0, 255, 32)
    ok = np.all(np.abs(candidates[:, None] - np.array(levels)[None]) >= _MIN_CONTRAST, axis=1)
    if ok.any():
        return float(candidates[ok][0])
    return 0.0 if np.mean(levels) > 127 else 255.0


def _segments_cross(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> bool:
    def orient(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    return orient(a0, a1, b0) != orient(a0, a1, b1) and orient(b0, b1, a0) != orient(b0, b1, a1)


def _segment_distance(a0: np.ndarray, a1: np.ndarray, p: np.ndarray) -> float:
    d = a1 - a0
    t = np.clip(np.dot(p - a0, d) / max(np.dot(d, d), 1e-9), 0, 1)
    return float(np.linalg.norm(a0 + t * d - p))


def _draw_lines(rng, img, bg):
    h, w = img.shape
    segments: list[tuple[np.ndarray, np.ndarray]] = []
    gap = 4.0
    for _ in range(rng.integers(1, 5) * 4):  # attempts
        if len(segments) >= 4:
            break
        p0 = rng.uniform([2, 2], [w - 3, h - 3])
        p1 = rng.uniform([2, 2], [w - 3, h - 3])
        if np.linalg.norm(p1 - p0) < min(h, w) / 4:
            continue
        clash = any(_segments_cross(p0, p1, q0, q1) or min(_segment_distance(q0, q1, p0), _segment_distance(
            q0, q1, p1), _segment_distance(p0, p1, q0), _segment_distance(p0, p1, q1)) < gap for q0, q1 in segments)
        if clash:
            continue
        segments.append((p0, p1))
    corners = []
    for p0, p1 in segments:
        colour = _contrasting(rng, bg[int(p0[1]), int(p0[0])], bg[int(p1[1]), int(p1[0])])
        thickness = int(rng.integers(1, 4))
        cv2.line(img, tuple(_fixed(p0)), tuple(_fixed(p1)), colour, thickness, cv2.LINE_AA, _SHIFT)
        corners += [p0, p1]
    return corners


def _interior_angles(vertices: np.ndarray) -> np.ndarray:
    prev = np.roll(vertices, 1, axis=0) - vertices
    nxt = np.roll(vertices, -1, axis=0) - vertices
    cos = (prev * nxt).sum(1) / (np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1) + 1e-9)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def _draw_polygon(rng, img, bg):
    h, w = img.shape
    for _ in range(20):
        n = int(rng.integers(3, 6))
        radius = rng.uniform(0.25, 0.45) * min(h, w)
        centre = rng.uniform([radius, radius], [w - 1 - radius, h - 1 - radius])
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radii = radius * rng.uniform(0.6, 1.0, n)
        vertices = centre + np.stack([np.cos(angles), np.sin(angles)], 1) * radii[:, None]
        edges = np.linalg.norm(vertices - np.roll(vertices, 1, axis=0), axis=1)
        angles_deg = _interior_angles(vertices)
        if edges.min() > 6 and np.all((angles_deg > 25) & (angles_deg < 150)):
            break
    else:
        return []
    colour = _contrasting(rng, float(bg[int(centre[1]), int(centre[0])]), *[bg[int(y), int(x)] for x, y in vertices])
    cv2.fillPoly(img, [_fixed(vertices)], colour, cv2.LINE_AA, _SHIFT)
    return list(vertices)


def _draw_star(rng, img, bg):
    h, w = img.shape
    n = int(rng.integers(3, 7))
    radius = rng.uniform(0.3, 0.45) * min(h, w)
    centre = rng.uniform([radius, radius], [w - 1 - radius, h - 1 - radius])
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    if n > 1 and np.min(np.diff(np.r_[angles, angles[0] + 2 * np.pi])) < np.radians(25):
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 2 * np.pi)
    tips = centre + np.stack([np.cos(angles), np.sin(angles)], 1) * (radius * rng.uniform(0.6, 1.0, n))[:, None]
    colour = _contrasting(rng, float(bg[int(centre[1]), int(centre[0])]), *[bg[int(y), int(x)] for x, y in tips])
    thickness = int(rng.integers(1, 4))
    for tip in tips:
        cv2.line(img, tuple(_fixed(centre)), tuple(_fixed(tip)), colour, thickness, cv2.LINE_AA, _SHIFT)
    return [centre, *tips]


def _draw_checkerboard(rng, img, bg):
    h, w = img.shape
    rows, cols = int(rng.integers(2, 6)), int(rng.integers(2, 6))
    span = rng.uniform(0.5, 0.85) * min(h, w)
    cell = span / max(rows, cols)
    origin = np.array([(w - 1 - cols * cell) / 2, (h - 1 - rows * cell) / 2])
    gx, gy = np.meshgrid(np.arange(cols + 1), np.arange(rows + 1))
    grid = origin + np.stack([gx, gy], -1) * cell  # (rows+1, cols+1, 2)
    src = np.float32([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]])
    jitter = rng.uniform(-0.12, 0.12, (4, 2)) * [w, h]
    warp = cv2.getPerspectiveTransform(src, (src + jitter).astype(np.float32))
    grid = cv2.perspectiveTransform(grid.reshape(-1, 1, 2).astype(np.float64), warp).reshape(rows + 1, cols + 1, 2)
    level = float(bg.mean())
    dark = _contrasting(rng, level)
    light = _contrasting(rng, dark)
    for r in range(rows):
        for c in range(cols):
            quad = np.array([grid[r, c], grid[r, c + 1], grid[r + 1, c + 1], grid[r + 1, c]])
            cv2.fillPoly(img, [_fixed(quad)], dark if (r + c) % 2 else light, cv2.LINE_AA, _SHIFT)
    return list(grid.reshape(-1, 2))


def _draw_cube(rng, img, bg):
    h, w = img.shape
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    normals = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], np.float64)
    rotation, _ = cv2.Rodrigues(rng.normal(0, 1, 3))
    distance = rng.uniform(5, 8)
    cam = cube @ rotation.T + [0, 0, distance]
    focal = rng.uniform(0.7, 1.0) * min(h, w) * distance / 4
    centre = np.array([w - 1, h - 1]) / 2 + rng.uniform(-0.1, 0.1, 2) * [w, h]
    pixels = cam[:, :2] / cam[:, 2:3] * focal + centre
    face_centres = cam[np.array(faces)].mean(1)
    facing = ((normals @ rotation.T) * -face_centres).sum(1) > 0
    visible = sorted({v for f, show in zip(faces, facing) if show for v in f})
    colours: list[float] = [float(bg.mean())]
    for f, show in zip(faces, facing):
        if show:
            colours.append(_contrasting(rng, *colours))
            cv2.fillPoly(img, [_fixed(pixels[f])], colours[-1], cv2.LINE_AA, _SHIFT)
    return list(pixels[visible])


def _draw_ellipses(rng, img, bg):
    h, w = img.shape
    placed: list[tuple[np.ndarray, float]] = []
    for _ in range(30):
        if len(placed) >= 4:
            break
        axes = rng.uniform(0.06, 0.22, 2) * min(h, w)
        centre = rng.uniform(axes.max() + 1, [w - 2 - axes.max(), h - 2 - axes.max()])
        if any(np.linalg.norm(centre - c) < r + axes.max() + 2 for c, r in placed):
            continue
        placed.append((centre, float(axes.max())))
        colour = _contrasting(rng, float(bg[int(centre[1]), int(centre[0])]))
        cv2.ellipse(img, tuple(_fixed(centre)), tuple(_fixed(axes)), float(rng.uniform(0, 180)), 0, 360, colour, -1,
                    cv2.LINE_AA, _SHIFT)
    return []


_DRAW = {"lines": _draw_lines, "polygon": _draw_polygon, "star": _draw_star, "checkerboard": _draw_checkerboard,
         "cube": _draw_cube, "ellipses": _draw_ellipses}


def render_synthetic(rng: np.random.Generator, height: int, width: int, shape: str | None = None,
                     noise: float = 6.0) -> SyntheticImage:
    """One image of `shape` (random if None) with its in-image corners, light blur, Gaussian noise (σ, grey levels)."""
    shape = shape or SHAPES[int(rng.integers(len(SHAPES)))]
    if shape not in SHAPES:
        raise ValueError(f"unknown synthetic shape {shape!r}; choose from {', '.join(SHAPES)}")
    bg = _background(rng, height, width)
    img = bg.copy()
    if shape == "noise":
        img = cv2.GaussianBlur(rng.uniform(0, 255, (height, width)).astype(np.float32), (0, 0), rng.uniform(0.5, 2))
        corners: list = []
    else:
        corners = _DRAW[shape](rng, img, bg)
    img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.0))
    img = img + rng.normal(0, noise, img.shape)
    points = np.array(corners, np.float32).reshape(-1, 2)
    keep = (points[:, 0] >= 0) & (points[:, 1] >= 0) & (points[:, 0] <= width - 1) & (points[:, 1] <= height - 1)
    return SyntheticImage(np.clip(img, 0, 255).astype(np.uint8), points[keep], shape)


def corner_labels(corners: np.ndarray, height: int, width: int, cell: int = 8,
                  rng: np.random.Generator | None = None) -> np.ndarray:
    """(H/8, W/8) int64 targets for the 65-way detector: the in-cell index (row·8 + col) of a corner, 64 if none.

    A cell holding several corners is labelled with one of them, chosen at random as in SuperPoint.
    """
    hc, wc = height // cell, width // cell
    labels = np.full((hc, wc), cell * cell, np.int64)
    pts = np.asarray(corners, np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return labels
    col = np.rint(pts[:, 0]).astype(np.int64)
    row = np.rint(pts[:, 1]).astype(np.int64)
    ok = (col >= 0) & (row >= 0) & (col < wc * cell) & (row < hc * cell)
    col, row = col[ok], row[ok]
    order = rng.permutation(len(col)) if rng is not None else np.arange(len(col))
    col, row = col[order], row[order]
    cell_index = (row // cell) * wc + col // cell
    _, first = np.unique(cell_index, return_index=True)
    flat = labels.reshape(-1)
    flat[cell_index[first]] = (row[first] % cell) * cell + col[first] % cell
    return labels
