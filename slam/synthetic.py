"""A synthetic world for exercising SLAM without images: landmarks on the walls and floor of a box room.

Features are what an ideal detector would report: visible landmarks projected with pixel noise, per-landmark
descriptors with observation noise, a share of spurious keypoints, and a depth image ray-cast from the room's
geometry. Used by the SLAM tests and the latency benchmark.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from datasets.camera import Camera
from datasets.trajectory import Trajectory
from frontend.features import Features
from slam.geometry import invert, project


@dataclass
class SyntheticWorld:
    """Landmarks (N×3, world z up) with unit descriptors (N×D) and a detection strength, inside an axis-aligned box."""

    landmarks: np.ndarray
    descriptors: np.ndarray
    strength: np.ndarray
    room_min: np.ndarray
    room_max: np.ndarray


def make_room(n_landmarks: int = 6000, half_size: float = 3.0, height: float = 2.6, dim: int = 256,
              floor_share: float = 0.25, seed: int = 0) -> SyntheticWorld:
    """Landmarks spread uniformly over the four walls (by area) and, for `floor_share` of them, the floor."""
    rng = np.random.default_rng(seed)
    n_floor = int(round(n_landmarks * floor_share))
    n_wall = n_landmarks - n_floor
    wall = rng.integers(0, 4, n_wall)
    along = rng.uniform(-half_size, half_size, n_wall)
    z = rng.uniform(0.0, height, n_wall)
    side = np.where(wall % 2 == 0, -half_size, half_size)
    x = np.where(wall < 2, side, along)
    y = np.where(wall < 2, along, side)
    walls = np.column_stack([x, y, z])
    floor = np.column_stack([rng.uniform(-half_size, half_size, (n_floor, 2)), np.zeros(n_floor)])
    descriptors = rng.normal(size=(n_landmarks, dim)).astype(np.float32)
    descriptors /= np.linalg.norm(descriptors, axis=1, keepdims=True)
    return SyntheticWorld(np.vstack([walls, floor]), descriptors, rng.uniform(0, 1, n_landmarks),
                          np.array([-half_size, -half_size, 0.0]), np.array([half_size, half_size, height]))


@dataclass(frozen=True)
class SensorModel:
    """How the ideal detector degrades. descriptor_noise is the norm of the noise added before re-normalising;
    binary descriptors are the landmark descriptor's sign bits with `bit_flip` of them flipped."""

    pixel_noise: float = 0.7
    descriptor_noise: float = 0.3
    bit_flip: float = 0.05
    outlier_fraction: float = 0.05
    detection_rate: float = 0.9
    max_features: int = 1000
    max_range: float = 8.0
    border: float = 8.0
    binary: bool = False
    depth_noise: float = 0.003  # σ_z = depth_noise · z² (stereo-like), metres


@dataclass
class SyntheticFrame:
    t: float
    features: Features
    landmark_ids: np.ndarray  # per keypoint, -1 for spurious ones
    depth: np.ndarray | None  # H×W uint16 millimetres


def _describe(world: SyntheticWorld, ids: np.ndarray, sensor: SensorModel, rng: np.random.Generator) -> np.ndarray:
    base = world.descriptors[ids]
    if sensor.binary:
        bits = (base > 0) ^ (rng.random(base.shape) < sensor.bit_flip)
        return np.packbits(bits, axis=1)[:, :32]
    d = base + sensor.descriptor_noise * rng.normal(size=base.shape).astype(np.float32) / np.sqrt(base.shape[1])
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def observe(world: SyntheticWorld, camera: Camera, T_world_cam: np.ndarray, sensor: SensorModel,
            rng: np.random.Generator) -> tuple[Features, np.ndarray]:
    """Keypoints (strongest first) of the landmarks this camera sees, plus spurious ones; and their landmark ids."""
    uv, z = project(camera.K, invert(T_world_cam), world.landmarks)
    b = sensor.border
    seen = (z > 0.1) & (z < sensor.max_range) & (uv[:, 0] >= b) & (uv[:, 0] <= camera.width - 1 - b) \
        & (uv[:, 1] >= b) & (uv[:, 1] <= camera.height - 1 - b) & (rng.random(len(z)) < sensor.detection_rate)
    ids = np.flatnonzero(seen)
    scores = world.strength[ids] + rng.normal(0, 0.1, len(ids))
    n_out = int(round(sensor.outlier_fraction * len(ids)))
    keep = np.argsort(-scores)[: max(sensor.max_features - n_out, 0)]
    ids, scores = ids[keep], scores[keep]
    kp = uv[ids] + rng.normal(0, sensor.pixel_noise, (len(ids), 2))
    desc = _describe(world, ids, sensor, rng)
    # spurious detections: random places, descriptors of random other landmarks (confusable, not random noise)
    out_kp = np.column_stack([rng.uniform(b, camera.width - 1 - b, n_out), rng.uniform(b, camera.height - 1 - b, n_out)])
    out_desc = _describe(world, rng.integers(0, len(world.landmarks), n_out), sensor, rng)
    kp = np.vstack([kp, out_kp]).astype(np.float32)
    desc = np.vstack([desc, out_desc])
    scores = np.concatenate([scores, rng.uniform(0, 1, n_out)]).astype(np.float32)
    lm = np.concatenate([ids, np.full(n_out, -1)])
    order = np.argsort(-scores, kind="stable")
    return Features(kp[order], scores[order], desc[order], sensor.binary, (camera.width, camera.height)), lm[order]


@functools.lru_cache(maxsize=4)
def _pixel_rays(camera: Camera) -> np.ndarray:
    """3×H×W camera-frame rays of every pixel, with unit optical-axis component (so ray length t is depth z)."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float32), np.arange(camera.height, dtype=np.float32))
    return np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)])


def depth_image(world: SyntheticWorld, camera: Camera, T_world_cam: np.ndarray, sensor: SensorModel,
                rng: np.random.Generator) -> np.ndarray:
    """Depth (uint16 mm, z along the optical axis) of the room's box surfaces, ray-cast from inside the room."""
    rays = _pixel_rays(camera)
    R = T_world_cam[:3, :3].astype(np.float32)
    c = T_world_cam[:3, 3]
    z = np.full((camera.height, camera.width), np.inf, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):  # slab method: the exit distance along each world axis, nearest one wins
            d = R[axis, 0] * rays[0] + R[axis, 1] * rays[1] + R[axis, 2] * rays[2]
            exit_plane = np.where(d > 0, np.float32(world.room_max[axis]), np.float32(world.room_min[axis]))
            t = (exit_plane - np.float32(c[axis])) / d
            np.minimum(z, np.where(np.isfinite(t) & (t >= 0), t, np.inf), out=z)
    z += rng.standard_normal(z.shape, dtype=np.float32) * np.float32(sensor.depth_noise) * z * z
    z = np.where(z < sensor.max_range, z, 0.0)
    return np.clip(np.rint(z * 1000), 0, 65535).astype(np.uint16)


def sequence(world: SyntheticWorld, camera: Camera, trajectory: Trajectory, sensor: SensorModel, seed: int = 0,
             with_depth: bool = False) -> Iterator[SyntheticFrame]:
    """Frames along a trajectory of T_world_cam poses."""
    rng = np.random.default_rng(seed)
    for t, T in zip(trajectory.t, trajectory.poses):
        features, ids = observe(world, camera, T, sensor, rng)
        yield SyntheticFrame(float(t), features, ids, depth_image(world, camera, T, sensor, rng) if with_depth else None)
