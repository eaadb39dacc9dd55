"""Synthetic stand-ins for the active-IR simulator (datasets.sim), for tests and benchmarks of the denoise room:
office-like albedo images, a D455-like dot pattern, dotted IR exposures of them under more or less ambient light, and
textured planes seen by a D455-like rig (IR1 with depth, and the colour camera) as Frames.

The dot figures follow DESIGN.md's measurements of real emitter-on frames at 640×480: ~5000 dots, nearest-neighbour
spacing ~7 px, blobs of ~22 px (Gaussian σ ≈ 1.3 px above a 20-level top-hat threshold), top-hat contrast up to ~160.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from datasets.camera import D455_IR_640, Camera, Rig
from datasets.frame import Frame


def synthetic_albedo(height: int, width: int, rng: np.random.Generator, shapes: int = 24) -> np.ndarray:
    """H×W float32 albedo in [0.05, 0.95]: a shaded background, rectangles, ellipses and thin lines with sharp edges,
    and a faint fine texture — the structure a keypoint frontend needs kept."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    a = 0.35 + 0.25 * (xx / width) * rng.uniform(-1, 1) + 0.2 * (yy / height) * rng.uniform(-1, 1)
    scale = max(height, width)
    for _ in range(shapes):
        value = float(rng.uniform(0.05, 0.95))
        cx, cy = rng.uniform(0, width), rng.uniform(0, height)
        sx, sy = rng.uniform(0.03, 0.2, 2) * scale
        if rng.random() < 0.5:
            a[(np.abs(xx - cx) < sx) & (np.abs(yy - cy) < sy)] = value
        else:
            a[((xx - cx) / sx) ** 2 + ((yy - cy) / sy) ** 2 < 1] = value
    for _ in range(shapes // 3):
        p0 = tuple(int(v) for v in rng.uniform(0, [width, height]))
        p1 = tuple(int(v) for v in rng.uniform(0, [width, height]))
        cv2.line(a, p0, p1, float(rng.uniform(0.05, 0.95)), int(rng.integers(1, 3)), cv2.LINE_AA)
    texture = cv2.GaussianBlur(rng.standard_normal((height, width)).astype(np.float32), (0, 0), 0.8)
    return np.clip(a + 0.03 * texture, 0.05, 0.95).astype(np.float32)


def dot_pattern(height: int, width: int, rng: np.random.Generator, spacing: float = 7.8,
                sigma: float = 1.3) -> np.ndarray:
    """H×W float32 projector pattern with peaks near 1: a jittered grid of Gaussian dots (a pseudo-random pattern as
    a D4xx projects) with lognormal per-dot speckle."""
    gy, gx = np.mgrid[0:height:spacing, 0:width:spacing]
    n = gx.size
    x = gx.ravel() + rng.uniform(-0.45, 0.45, n) * spacing
    y = gy.ravel() + rng.uniform(-0.45, 0.45, n) * spacing
    keep = (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
    x, y = x[keep], y[keep]
    amplitude = rng.lognormal(0.0, 0.3, x.size)
    impulses = np.zeros((height, width), np.float64)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, width - 1), np.minimum(y0 + 1, height - 1)
    for xi, yi, wgt in ((x0, y0, (1 - fx) * (1 - fy)), (x1, y0, fx * (1 - fy)),
                        (x0, y1, (1 - fx) * fy), (x1, y1, fx * fy)):
        np.add.at(impulses, (yi, xi), amplitude * wgt)
    peak = 1.0 / (2 * np.pi * sigma ** 2)  # a unit impulse blurred by the Gaussian peaks at this
    return (cv2.GaussianBlur(impulses, (0, 0), sigma) / peak).astype(np.float32)


def dotted_ir(albedo: np.ndarray, dots: np.ndarray, ambient: float, power: float, rng: np.random.Generator,
              set_point: float = 100.0, highlight: float = 230.0, read_noise: float = 2.0) -> np.ndarray:
    """An emitter-on IR exposure, uint8: radiance albedo·(ambient + power·dots), auto-exposure toward a mean of
    `set_point` grey levels that keeps the 99th percentile at most at `highlight` (so dots do not all saturate),
    shot noise (variance ∝ signal) and read noise, 8-bit clipping."""
    radiance = albedo * (ambient + power * dots)
    gain = min(set_point / max(float(radiance.mean()), 1e-6), highlight / max(float(np.percentile(radiance, 99)), 1e-6))
    signal = radiance * gain
    noisy = signal + rng.standard_normal(signal.shape) * np.sqrt(0.5 * signal + read_noise ** 2)
    return np.clip(np.round(noisy), 0, 255).astype(np.uint8)


# ambient : dot power of the three lighting regimes the paper cares about (bright room, low light, extreme low light)
REGIMES: dict[str, tuple[float, float]] = {"bright": (1.0, 0.35), "low-light": (0.25, 1.0), "dark": (0.01, 1.0)}


def dotted_example(height: int, width: int, regime: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(dotted IR uint8, clean uint8) of one synthetic scene; clean is the albedo as a well-lit camera sees it."""
    rng = np.random.default_rng(seed)
    albedo = synthetic_albedo(height, width, rng)
    ambient, power = REGIMES[regime]
    ir = dotted_ir(albedo, dot_pattern(height, width, rng), ambient, power, rng)
    return ir, np.round(albedo * 230).astype(np.uint8)


@dataclass
class PlaneScene:
    """A textured fronto-parallel plane at `distance` metres in front of IR1 (the world frame), optionally with a
    nearer rectangular occluder. The texture spans `texture_width` metres in X, centred on the optical axis."""

    texture: np.ndarray  # float32 albedo image
    distance: float = 2.0
    texture_width: float = 4.0
    occluder: tuple[float, float, float, float, float] | None = None  # x0, x1, y0, y1 (metres), z
    occluder_albedo: float = 0.15


def render_plane(scene: PlaneScene, camera: Camera, T_ir1_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(albedo H×W float32, camera-frame depth H×W float32 metres, 0 where nothing is hit) seen by `camera` at
    pose `T_ir1_cam` in the IR1 frame: exact ray–plane intersections, the texture sampled bilinearly."""
    vv, uu = np.mgrid[0:camera.height, 0:camera.width].astype(np.float64)
    rays = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu)], axis=-1)
    R, origin = T_ir1_cam[:3, :3], T_ir1_cam[:3, 3]
    directions = rays @ R.T  # per pixel, the IR1-frame direction of a camera ray with camera-frame z = 1

    def hit(z_plane: float) -> tuple[np.ndarray, np.ndarray]:
        s = (z_plane - origin[2]) / directions[..., 2]
        return s, origin + directions * s[..., None]

    s, points = hit(scene.distance)
    metres_per_px = scene.texture_width / scene.texture.shape[1]
    map_x = (points[..., 0] / metres_per_px + scene.texture.shape[1] / 2).astype(np.float32)
    map_y = (points[..., 1] / metres_per_px + scene.texture.shape[0] / 2).astype(np.float32)
    albedo = cv2.remap(scene.texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    depth = np.where(s > 0, s, 0.0)
    if scene.occluder is not None:
        x0, x1, y0, y1, z = scene.occluder
        so, po = hit(z)
        blocked = (so > 0) & (po[..., 0] >= x0) & (po[..., 0] <= x1) & (po[..., 1] >= y0) & (po[..., 1] <= y1)
        albedo = np.where(blocked, scene.occluder_albedo, albedo)
        depth = np.where(blocked, so, depth)
    return albedo.astype(np.float32), depth.astype(np.float32)


def synthetic_rig(height: int = 480, width: int = 640) -> Rig:
    """A D455-like rig at IR1 size (width × height): the colour camera 59 mm to the right (DESIGN.md), slightly
    rotated, with its own resolution and a narrower field of view, so the warp meets every case it meets on a real
    device (resampling, a strip out of view, parallax occlusion)."""
    s = width / D455_IR_640.width
    ir1 = D455_IR_640.scaled(s)
    colour = Camera(int(round(1.25 * width)), int(round(1.25 * height)), 560.0 * s, 560.0 * s,
                    (1.25 * width - 1) / 2 + 3.0 * s, (1.25 * height - 1) / 2 - 2.0 * s)
    angle = np.deg2rad(0.5)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    T[:3, 3] = [0.059, 0.0, 0.0]
    return Rig(ir1=ir1, color=colour, T_ir1_color=T)


def synthetic_sequence(frames: int, height: int, width: int, seed: int, regime: str = "low-light",
                       rig: Rig | None = None) -> tuple[Rig, list[Frame]]:
    """A rig and `frames` emitter-on Frames of textured planes at 1.5–3 m: dotted IR1, IR1-aligned depth (mm) and
    the colour image, the shape of what the bag reader yields."""
    rig = rig or synthetic_rig(height, width)
    rng = np.random.default_rng(seed)
    ambient, power = REGIMES[regime]
    out = []
    for index in range(frames):
        texture = cv2.GaussianBlur(synthetic_albedo(2 * height, 2 * width, rng), (0, 0), 1.0)
        scene = PlaneScene(texture, distance=float(rng.uniform(1.5, 3.0)))
        albedo_ir, depth = render_plane(scene, rig.ir1, np.eye(4))
        albedo_colour, _ = render_plane(scene, rig.color, rig.T_ir1_color)
        ir = dotted_ir(albedo_ir, dot_pattern(height, width, rng), ambient, power, rng)
        colour = np.repeat(np.round(albedo_colour * 230).astype(np.uint8)[..., None], 3, axis=2)
        depth_mm = np.round(depth / rig.depth_scale).astype(np.uint16)
        out.append(Frame(t=index / 30.0, ir=ir, depth=depth_mm, color=colour, emitter_on=True, index=index))
    return rig, out
