"""The free floor of a room as a ground robot sees it, and where a long path fits on it.

The scenes guarantee only a 2-2.4 m drive square; the paper's laps are about 5 × 3 m, so a path is placed on the
whole floor instead: obstacles are the floor footprints (bounding boxes) of everything that reaches below the camera's
top height, plus the room's walls, and a path fits when every camera position keeps `margin` metres from all of them.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from datasets.errors import InputError
from datasets.sim.scene import Box, Scene

ROBOT_TOP_M = 0.7  # objects whose bottom is above this are passed under (the scene tests use the same drive volume)
CLEARANCE_M = 0.4  # the scenes' contract: objects stay >= 0.4 m from where the robot drives
GRID_M = 0.05  # search grid; the chosen placement is re-checked exactly
HEADING_STEP_DEG = 5.0


@dataclass(frozen=True)
class FreeFloor:
    """The room's floor rectangle (lo, hi xy) and the xy footprints (x0, y0, x1, y1) of the obstacles on it."""

    name: str
    lo: np.ndarray
    hi: np.ndarray
    footprints: np.ndarray  # M×4

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """Exact distance from each xy point to the nearest wall or obstacle footprint (0 inside one)."""
        xy = np.atleast_2d(np.asarray(xy, np.float64))
        walls = np.minimum(xy - self.lo, self.hi - xy).min(axis=1)
        if not len(self.footprints):
            return np.maximum(walls, 0.0)
        f = self.footprints
        dx = np.maximum(np.maximum(f[None, :, 0] - xy[:, None, 0], xy[:, None, 0] - f[None, :, 2]), 0.0)
        dy = np.maximum(np.maximum(f[None, :, 1] - xy[:, None, 1], xy[:, None, 1] - f[None, :, 3]), 0.0)
        return np.maximum(np.minimum(walls, np.hypot(dx, dy).min(axis=1)), 0.0)


def free_floor(scene: Scene) -> FreeFloor:
    """The floor of `scene` with what a ground robot could hit on it."""
    lo, hi = scene.bounds
    rects = []
    for p in scene.primitives:
        if isinstance(p, Box) and p.inward:
            continue  # the room shell: its walls are the floor's edges
        plo, phi = p.aabb
        if plo[2] > ROBOT_TOP_M:
            continue
        rects.append([plo[0], plo[1], phi[0], phi[1]])
    return FreeFloor(scene.name, lo[:2].astype(np.float64), hi[:2].astype(np.float64),
                     np.asarray(rects, np.float64).reshape(-1, 4))


def _clearance_map(floor: FreeFloor) -> np.ndarray:
    """Clearance (m) at the centres of GRID_M cells over the floor, rows along y."""
    size = np.ceil((floor.hi - floor.lo) / GRID_M).astype(int)
    free = np.ones((size[1] + 2, size[0] + 2), np.uint8)  # one blocked cell of wall on every side
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = 0
    for x0, y0, x1, y1 in floor.footprints:
        i0, j0 = np.floor((np.array([x0, y0]) - floor.lo) / GRID_M).astype(int) + 1
        i1, j1 = np.ceil((np.array([x1, y1]) - floor.lo) / GRID_M).astype(int) + 1
        free[max(j0, 0):max(j1, 0), max(i0, 0):max(i1, 0)] = 0
    return cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * GRID_M


def rotation_2d(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def place_path(floor: FreeFloor, xy: np.ndarray, label: str, margin: float = CLEARANCE_M) -> tuple[float, np.ndarray]:
    """The rotation and offset (theta, t) that put the planar path `xy` (N×2, any frame) where its smallest clearance
    is largest, world = R(theta) @ xy + t; InputError naming the scene if even that is below `margin`."""
    xy = np.asarray(xy, np.float64)
    centre = (xy.min(0) + xy.max(0)) / 2
    local = xy - centre
    pts = np.unique(np.round(local / GRID_M).astype(int), axis=0) * GRID_M  # one sample per grid cell
    dist = _clearance_map(floor)
    best = (-np.inf, 0.0, np.zeros(2))
    for theta in np.radians(np.arange(0.0, 360.0, HEADING_STEP_DEG)):
        cells = np.round(pts @ rotation_2d(theta).T / GRID_M).astype(int)
        lo = cells.min(0)
        kernel = np.zeros(tuple((cells.max(0) - lo + 1)[::-1]), np.uint8)
        kernel[cells[:, 1] - lo[1], cells[:, 0] - lo[0]] = 1
        # the path's smallest clearance with its centre at each cell: an erosion by its cells, walls beyond the map
        eroded = cv2.erode(dist, kernel, anchor=(int(-lo[0]), int(-lo[1])), borderType=cv2.BORDER_CONSTANT,
                           borderValue=0.0)
        j, i = np.unravel_index(int(np.argmax(eroded)), eroded.shape)
        if eroded[j, i] > best[0] + 1e-6:
            best = (float(eroded[j, i]), float(theta), floor.lo + (np.array([i, j]) - 0.5) * GRID_M)
    _, theta, t = best
    world = local @ rotation_2d(theta).T + t
    worst = float(floor.clearance(world).min()) if np.isfinite(best[0]) else 0.0
    if worst < margin:
        raise InputError(f"{label} does not fit scene {floor.name!r}: at best it passes {worst:.2f} m from an "
                         f"obstacle or wall (needs {margin:.2f} m)")
    return theta, t - rotation_2d(theta) @ centre
