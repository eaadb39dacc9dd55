"""Ray casting against a Scene: nearest hits for camera images (with screen-space bounding-box culling) and for
free ray bundles (projector dots, shadow maps), then the surface (point, normal, albedo, gloss) at each hit."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.camera import Camera
from datasets.sim.scene import Scene

NEAR_Z = 0.02  # metres; primitives with a bounding-box corner closer than this to the image plane are not culled


@dataclass
class Hits:
    """Nearest hit per ray: t is the ray parameter (the depth z for camera rays, whose directions have z = 1 in the
    camera frame), inf where nothing was hit; prim indexes scene.primitives, −1 where nothing was hit."""

    t: np.ndarray
    prim: np.ndarray


@dataclass
class Surface:
    """Surface seen along each ray (component-first arrays, N rays): points and unit normals (3×N, normals turned
    toward the ray origin), albedo (4×N: visible R, G, B and NIR), gloss, shininess and dot_spread (N)."""

    points: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    gloss: np.ndarray
    shininess: np.ndarray
    dot_spread: np.ndarray


def camera_rays(camera: Camera) -> np.ndarray:
    """3×H×W ray directions in the camera optical frame with z = 1 (so a hit's ray parameter is its depth)."""
    u = (np.arange(camera.width, dtype=np.float32) - camera.cx) / camera.fx
    v = (np.arange(camera.height, dtype=np.float32) - camera.cy) / camera.fy
    x, y = np.meshgrid(u, v)
    return np.stack([x, y, np.ones_like(x)])


def rotate(R: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Apply a 3×3 rotation to component-first directions (3×...), in float32."""
    R = R.astype(np.float32)
    return np.stack([R[i, 0] * dirs[0] + R[i, 1] * dirs[1] + R[i, 2] * dirs[2] for i in range(3)])


_BOX_EDGES = np.array([(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit])


def tangent_rect(aabb, T_world_frame: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) in the tangent plane (x/z, y/z) of a frame bounding the part of a world box in front of
    it (the box is clipped at z = NEAR_Z first), None if none of it is."""
    lo, hi = aabb
    corners = np.array([[(hi if i & 1 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 4 else lo)[2]]
                        for i in range(8)])
    local = (corners - T_world_frame[:3, 3]) @ T_world_frame[:3, :3]
    front = local[:, 2] >= NEAR_Z
    if not front.any():
        return None
    keep = [local[front]]
    a, b = local[_BOX_EDGES[:, 0]], local[_BOX_EDGES[:, 1]]
    crossing = (a[:, 2] >= NEAR_Z) != (b[:, 2] >= NEAR_Z)
    if crossing.any():
        a, b = a[crossing], b[crossing]
        s = (NEAR_Z - a[:, 2]) / (b[:, 2] - a[:, 2])
        keep.append(a + s[:, None] * (b - a))
    pts = np.concatenate(keep)
    x, y = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
    return x.min(), x.max(), y.min(), y.max()


def _screen_rect(aabb, camera: Camera, T_world_cam: np.ndarray) -> tuple[int, int, int, int] | None:
    """Pixel rectangle (v0, v1, u0, u1) that contains the projection of a world box, None if it is not in view."""
    rect = tangent_rect(aabb, T_world_cam)
    if rect is None:
        return None
    x0, x1, y0, y1 = rect
    u0 = max(int(np.floor(camera.fx * x0 + camera.cx)) - 1, 0)
    u1 = min(int(np.ceil(camera.fx * x1 + camera.cx)) + 2, camera.width)
    v0 = max(int(np.floor(camera.fy * y0 + camera.cy)) - 1, 0)
    v1 = min(int(np.ceil(camera.fy * y1 + camera.cy)) + 2, camera.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return v0, v1, u0, u1


def cast_camera(scene: Scene, camera: Camera, T_world_cam: np.ndarray, rays_cam: np.ndarray) -> tuple[Hits, np.ndarray]:
    """Nearest hits for every pixel; each primitive is only tested inside its projected bounding rectangle.

    rays_cam: camera_rays(camera). Returns the hits (H×W) and the world ray directions (3×H×W).
    """
    origin = T_world_cam[:3, 3]
    dirs = rotate(T_world_cam[:3, :3], rays_cam)
    t = np.full(rays_cam.shape[1:], np.inf, np.float32)
    prim = np.full(rays_cam.shape[1:], -1, np.int16)
    for k, p in enumerate(scene.primitives):
        rect = _screen_rect(p.aabb, camera, T_world_cam)
        if rect is None:
            continue
        v0, v1, u0, u1 = rect
        tk = p.intersect(origin, dirs[:, v0:v1, u0:u1])
        closer = tk < t[v0:v1, u0:u1]
        np.copyto(t[v0:v1, u0:u1], tk, where=closer)
        np.copyto(prim[v0:v1, u0:u1], np.int16(k), where=closer)
    return Hits(t, prim), dirs


def cast_rays(scene: Scene, T_world_frame: np.ndarray, dirs_local: np.ndarray) -> tuple[Hits, np.ndarray]:
    """Nearest hits for a bundle of rays from the origin of a frame (directions 3×N in that frame, z > 0), each
    primitive tested only on the rays inside its bounding box's tangent-plane rectangle. Returns the hits and the
    world directions."""
    dirs = rotate(T_world_frame[:3, :3], dirs_local)
    origin = T_world_frame[:3, 3]
    tx, ty = dirs_local[0] / dirs_local[2], dirs_local[1] / dirs_local[2]
    t = np.full(dirs.shape[1:], np.inf, np.float32)
    prim = np.full(dirs.shape[1:], -1, np.int16)
    for k, p in enumerate(scene.primitives):
        rect = tangent_rect(p.aabb, T_world_frame)
        if rect is None:
            continue
        x0, x1, y0, y1 = rect
        sel = np.nonzero((tx >= x0) & (tx <= x1) & (ty >= y0) & (ty <= y1))[0]
        if sel.size == 0:
            continue
        tk = p.intersect(origin, np.take(dirs, sel, axis=1))
        closer = tk < t[sel]
        t[sel[closer]] = tk[closer]
        prim[sel[closer]] = k
    return Hits(t, prim), dirs


def surface(scene: Scene, origin: np.ndarray, dirs: np.ndarray, hits: Hits, pixel_angle: float) -> Surface:
    """Surface attributes at the hits of rays (dirs 3×N, hits of N rays); pixel_angle (radians) sets the texture
    filter footprint. Rays that hit nothing get zero albedo and a normal facing back along the ray.

    Rays are sorted by primitive once, each primitive fills its contiguous slice, and one gather un-sorts."""
    n = dirs.shape[1]
    order = np.argsort(hits.prim, kind="stable")
    counts = np.bincount(hits.prim.astype(np.intp) + 1, minlength=len(scene.primitives) + 1)
    starts = np.concatenate([[0], np.cumsum(counts)])
    t = np.take(hits.t, order)
    t[:counts[0]] = 0  # rays that hit nothing sort first
    d = np.take(dirs, order, axis=1)
    inv_length = 1 / np.sqrt((d * d).sum(0))
    unit = d * inv_length
    points = d * t + origin.astype(np.float32)[:, None]
    normals = -unit
    albedo = np.zeros((4, n), np.float32)
    gloss = np.zeros(n, np.float32)
    shininess = np.ones(n, np.float32)
    spread = np.ones(n, np.float32)
    distance = t / inv_length
    for k, p in enumerate(scene.primitives):
        a, b = starts[k + 1], starts[k + 2]
        if a == b:
            continue
        patch = p.surface(points[:, a:b])
        u = unit[:, a:b]
        facing = patch.normals[0] * u[0] + patch.normals[1] * u[1] + patch.normals[2] * u[2]
        np.multiply(patch.normals, np.where(facing > 0, np.float32(-1), np.float32(1)), out=normals[:, a:b])
        footprint = distance[a:b] * np.float32(pixel_angle) / np.maximum(np.abs(facing), np.float32(0.25))
        faces = np.nonzero(np.bincount(patch.face, minlength=6))[0] if len(p.materials) > 1 else [0]
        for face in faces:
            mat = p.materials[min(int(face), len(p.materials) - 1)]
            if len(faces) == 1:
                sel, target = slice(None), slice(a, b)
            else:
                sel = np.nonzero(patch.face == face)[0]
                target = sel + a
            albedo[:, target] = mat.sample(patch.uv[:, sel], footprint[sel], patch.uv_per_metre)
            gloss[target] = mat.gloss
            shininess[target] = mat.shininess
            spread[target] = mat.dot_spread
    inverse = np.empty_like(order)
    inverse[order] = np.arange(n)
    return Surface(np.take(points, inverse, axis=1), np.take(normals, inverse, axis=1),
                   np.take(albedo, inverse, axis=1), np.take(gloss, inverse), np.take(shininess, inverse),
                   np.take(spread, inverse))
