"""The scene library: indoor rooms (offices, labs, warehouses) drawn from seeds, and the reserved test scenes.

Every room has walls, floor and ceiling, furniture along the walls, free-standing objects, posters and ArUco markers,
a free drive area (a square of side >= 2 m with every object >= 0.4 m outside it) for ground-robot laps, and an
FB target: an object against a wall with a clear corridor to it from the drive area. Names map to seeds through
CRC32, so a name always gives the same room. Training commands must call require_training_scene(name).
This module names and looks up the scenes; the rooms are drawn by datasets.sim.rooms with datasets.sim.room_builder.
"""
from __future__ import annotations

import zlib

import numpy as np

from datasets.errors import InputError
from datasets.sim.materials import Material
from datasets.sim.rooms import BUILDERS
from datasets.sim.scene import Quad, Scene

TRAINING_SCENES: tuple[str, ...] = (
    tuple(f"office-{i}" for i in range(1, 7)) + tuple(f"lab-{i}" for i in range(1, 5))
    + tuple(f"warehouse-{i}" for i in range(1, 5))
)
TEST_SCENES: tuple[str, ...] = ("test-office", "test-lab", "test-warehouse")
SCENE_NAMES: tuple[str, ...] = TRAINING_SCENES + TEST_SCENES


def require_training_scene(name: str) -> str:
    """The name, if training may use it; InputError for a reserved test scene or an unknown name."""
    if name in TEST_SCENES:
        raise InputError(f"scene {name!r} is reserved for testing; train on one of: {', '.join(TRAINING_SCENES)}")
    if name not in TRAINING_SCENES:
        raise InputError(f"unknown scene {name!r}; training scenes: {', '.join(TRAINING_SCENES)}")
    return name


def make_scene(name: str) -> Scene:
    """The room called `name` (one of SCENE_NAMES), the same every time."""
    if name not in SCENE_NAMES:
        raise InputError(f"unknown scene {name!r}; known scenes: {', '.join(SCENE_NAMES)}")
    kind = name.removeprefix("test-").split("-")[0]
    return BUILDERS[kind](name, zlib.crc32(name.encode()))


# ----------------------------------------------------------------------------------------------- small scenes
def flat_wall_scene(distance_m: float, material: Material, size_m: float = 30.0, camera_height_m: float = 1.0,
                    lights=((0.0, 0.0, 3.0),)) -> Scene:
    """One wall facing a camera at (0, 0, camera_height) that looks along +y (see wall_view_pose)."""
    wall = Quad([0.0, distance_m, camera_height_m], [1, 0, 0], [0, 0, -1], size_m, size_m, material)
    return Scene([wall], lights=np.asarray(lights, np.float64), name=f"wall-{distance_m:g}m")


def wall_view_pose(camera_height_m: float = 1.0) -> np.ndarray:
    """T_world_cam of the camera that flat_wall_scene faces (at the origin, looking along +y, z up)."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # columns: cam x = +x, cam y = −z, cam z = +y
    T[2, 3] = camera_height_m
    return T
