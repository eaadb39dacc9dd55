"""The scene library: indoor rooms (offices, labs, warehouses) drawn from seeds, and the reserved test scenes.

Every room has walls, floor and ceiling, furniture along the walls, free-standing objects, posters and ArUco markers,
a free drive area (a square of side >= 2 m with every object >= 0.4 m outside it) for ground-robot laps, and an
FB target: an object against a wall with a clear corridor to it from the drive area. Names map to seeds through
CRC32, so a name always gives the same room. Training commands must call require_training_scene(name).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from datasets.errors import InputError
from datasets.sim.materials import (Material, books, cardboard, carpet, ceiling_tiles, concrete, dark_fabric, door,
                                    foliage, metal, painted_wall, plastic, poster, whiteboard, wood)
from datasets.sim.scene import Box, DriveArea, Frustum, Quad, Scene

TRAINING_SCENES: tuple[str, ...] = (
    tuple(f"office-{i}" for i in range(1, 7)) + tuple(f"lab-{i}" for i in range(1, 5))
    + tuple(f"warehouse-{i}" for i in range(1, 5))
)
TEST_SCENES: tuple[str, ...] = ("test-office", "test-lab", "test-warehouse")
SCENE_NAMES: tuple[str, ...] = TRAINING_SCENES + TEST_SCENES

MAX_PRIMITIVES = 60  # ray-casting cost grows with the count; 20–60 keeps a frame within budget
_LARGEST_ITEM = 7  # primitives one wall item can add (a desk with a monitor and a marker)
_DOORS_MAX = 2
DRIVE_MARGIN_M = 0.45  # objects stay at least this far outside the drive square (the contract says >= 0.4 m)
CORRIDOR_WIDTH_M = 1.3  # free width of the approach from the drive area to the FB target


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
    return _BUILDERS[kind](name, zlib.crc32(name.encode()))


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


# ----------------------------------------------------------------------------------------------- room layout
@dataclass(frozen=True)
class _Rect:
    """An axis-aligned floor footprint."""

    x0: float
    y0: float
    x1: float
    y1: float

    def overlaps(self, other: "_Rect", gap: float = 0.0) -> bool:
        return not (self.x1 + gap <= other.x0 or other.x1 + gap <= self.x0
                    or self.y1 + gap <= other.y0 or other.y1 + gap <= self.y0)


@dataclass(frozen=True)
class _Wall:
    """A wall seen from inside: start corner, unit direction along it, inward normal, length; `face` is the index
    of an object's face that looks away from this wall (the object's front), in Box face order."""

    origin: np.ndarray
    along: np.ndarray
    normal: np.ndarray
    length: float
    front_face: int


class _RoomBuilder:
    """Lays out one room: shell, drive area, FB target, wall furniture, free objects, posters and markers."""

    def __init__(self, name: str, seed: int, size: tuple[float, float, float], floor: Material,
                 ceiling: Material) -> None:
        self.rng = np.random.default_rng([seed, 1])
        self.W, self.D, self.H = size
        W, D, H = size
        self._materials: dict[str, Material] = {}
        walls = (self.material("wall-a"), self.material("wall-b"))
        accent = self.rng.integers(0, 2, 4)
        shell = Box([W / 2, D / 2, H / 2], [W / 2, D / 2, H / 2],
                    (walls[accent[0]], walls[accent[1]], walls[accent[2]], walls[accent[3]], floor, ceiling),
                    inward=True)
        nx, ny = max(1, round(W / 3.0)), max(1, round(D / 3.0))
        lights = [[(i + 0.5) * W / nx, (j + 0.5) * D / ny, H - 0.05] for i in range(nx) for j in range(ny)]
        self.scene = Scene([shell], lights=np.array(lights), name=name)
        self.walls = (
            _Wall(np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), W, 3),
            _Wall(np.array([W, 0.0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), D, 0),
            _Wall(np.array([W, D]), np.array([-1.0, 0.0]), np.array([0.0, -1.0]), W, 2),
            _Wall(np.array([0.0, D]), np.array([0.0, -1.0]), np.array([1.0, 0.0]), D, 1),
        )
        half = float(self.rng.uniform(1.0, 1.2))
        centre = np.array([W / 2 + self.rng.uniform(-0.4, 0.4), D / 2 + self.rng.uniform(-0.4, 0.4)])
        self.scene.drive_area = DriveArea(centre, half)
        m = half + DRIVE_MARGIN_M
        self.keepout = [_Rect(centre[0] - m, centre[1] - m, centre[0] + m, centre[1] + m)]
        self.occupied: list[_Rect] = []
        self.wall_items: list[tuple[int, float, float, float]] = []  # (wall, s0, s1, top height)
        self.decals: list[tuple[int, float, float, float, float]] = []  # (wall, s0, s1, z0, z1)
        self.marker_ids = list(self.rng.permutation(50)[: int(self.rng.integers(9, 13))])

    # materials: each kind drawn once per room (from the room's seed), so a room has a consistent texture set
    def material(self, key: str) -> Material:
        if key not in self._materials:
            self._materials[key] = _MATERIALS[key](np.random.default_rng(int(self.rng.integers(2**31))))
        return self._materials[key]

    def fresh(self, factory) -> Material:
        """A new material instance (posters, whiteboards: every one different)."""
        return factory(np.random.default_rng(int(self.rng.integers(2**31))))

    # geometry helpers -------------------------------------------------------------------------------------
    def wall_rect(self, wall: int, s: float, width: float, depth: float) -> _Rect:
        w = self.walls[wall]
        a = w.origin + w.along * s
        b = w.origin + w.along * (s + width) + w.normal * depth
        return _Rect(min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))

    def free(self, rect: _Rect, gap: float = 0.08) -> bool:
        inside = rect.x0 >= 0.0 and rect.y0 >= 0.0 and rect.x1 <= self.W and rect.y1 <= self.D
        return (inside and not any(rect.overlaps(k) for k in self.keepout)
                and not any(rect.overlaps(o, gap) for o in self.occupied))

    def wall_box(self, wall: int, s: float, width: float, depth: float, z0: float, height: float,
                 side: Material, front: Material | None = None, inset: float = 0.0) -> Box:
        """A box against `wall` spanning [s, s + width] along it, [inset, inset + depth] out from it."""
        w = self.walls[wall]
        centre_xy = w.origin + w.along * (s + width / 2) + w.normal * (inset + depth / 2)
        half = [width / 2, depth / 2] if w.along[0] != 0 else [depth / 2, width / 2]
        faces = [side] * 6
        if front is not None:
            faces[w.front_face] = front
        box = Box([centre_xy[0], centre_xy[1], z0 + height / 2], [half[0], half[1], height / 2], tuple(faces))
        self.scene.primitives.append(box)
        return box

    def front_point(self, wall: int, s: float, depth: float, z: float) -> np.ndarray:
        w = self.walls[wall]
        xy = w.origin + w.along * s + w.normal * depth
        return np.array([xy[0], xy[1], z])

    def normal3(self, wall: int) -> np.ndarray:
        return np.array([*self.walls[wall].normal, 0.0])

    def claim(self, wall: int, s: float, width: float, depth: float, top: float) -> bool:
        rect = self.wall_rect(wall, s, width, depth)
        if not self.free(rect):
            return False
        self.occupied.append(rect)
        self.wall_items.append((wall, s, s + width, top))
        return True

    def decal_slot_free(self, wall: int, s0: float, s1: float, z0: float, z1: float) -> bool:
        if s0 < 0.15 or s1 > self.walls[wall].length - 0.15 or z1 > self.H - 0.2:
            return False
        hidden = any(w == wall and s0 < b + 0.05 and a - 0.05 < s1 and z0 < top + 0.05
                     for w, a, b, top in self.wall_items)
        overlapping = any(w == wall and s0 < b + 0.1 and a - 0.1 < s1 and z0 < d1 + 0.1 and c0 - 0.1 < z1
                          for w, a, b, c0, d1 in self.decals)
        return not hidden and not overlapping

    def add_wall_decal(self, width: float, height: float, z_range: tuple[float, float], make) -> bool:
        """Try a few random wall spots for a decal; make(centre, normal) adds it. True if one was placed."""
        for _ in range(30):
            wall = int(self.rng.integers(4))
            s0 = float(self.rng.uniform(0.15, max(0.16, self.walls[wall].length - width - 0.15)))
            z0 = float(self.rng.uniform(*z_range))
            if self.decal_slot_free(wall, s0, s0 + width, z0, z0 + height):
                self.decals.append((wall, s0, s0 + width, z0, z0 + height))
                make(self.front_point(wall, s0 + width / 2, 0.0, z0 + height / 2), self.normal3(wall))
                return True
        return False

    def add_wall_marker(self) -> None:
        if not self.marker_ids:
            return
        side = float(self.rng.uniform(0.15, 0.24))
        total = side * 8 / 6
        marker_id = int(self.marker_ids[-1])
        if self.add_wall_decal(total, total, (0.2, 1.0),
                               lambda c, n: self.scene.add_marker(marker_id, c, n, side)):
            self.marker_ids.pop()

    def marker_on_front(self, wall: int, s_mid: float, depth: float, z_mid: float, max_side: float) -> None:
        """An ArUco marker on the front face of a wall item (centre along-wall s_mid, height z_mid)."""
        if self.marker_ids and max_side >= 0.12:
            side = float(min(self.rng.uniform(0.14, 0.22), max_side))
            self.scene.add_marker(int(self.marker_ids.pop()), self.front_point(wall, s_mid, depth, z_mid),
                                  self.normal3(wall), side)

    def free_spot(self, radius: float) -> np.ndarray | None:
        """A random floor point whose square footprint of half-side radius is free."""
        for _ in range(60):
            x = float(self.rng.uniform(radius + 0.1, self.W - radius - 0.1))
            y = float(self.rng.uniform(radius + 0.1, self.D - radius - 0.1))
            rect = _Rect(x - radius, y - radius, x + radius, y + radius)
            if self.free(rect, gap=0.25):
                self.occupied.append(rect)
                return np.array([x, y])
        return None

    # the FB target and its corridor ----------------------------------------------------------------------
    def fb_wall(self) -> tuple[int, float]:
        """The wall with the most room in front of the drive area, and the along-wall position facing its centre."""
        c, h = self.scene.drive_area.centre, self.scene.drive_area.half_side
        gaps = [c[1] - h, self.W - c[0] - h, self.D - c[1] - h, c[0] - h]
        wall = int(np.argmax(gaps))
        w = self.walls[wall]
        s = float((np.array(c) - w.origin) @ w.along)
        return wall, s

    def reserve_corridor(self, wall: int, s: float, target_depth: float) -> None:
        c, h = self.scene.drive_area.centre, self.scene.drive_area.half_side
        w = self.walls[wall]
        wall_to_centre = float((c - w.origin) @ w.normal)
        near = target_depth + 0.02
        far = wall_to_centre - h
        a = w.origin + w.along * (s - CORRIDOR_WIDTH_M / 2) + w.normal * near
        b = w.origin + w.along * (s + CORRIDOR_WIDTH_M / 2) + w.normal * far
        self.keepout.append(_Rect(min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1])))

    def finish(self, fb_point: np.ndarray, n_posters: int, n_wall_markers: int) -> Scene:
        for _ in range(int(self.rng.integers(1, _DOORS_MAX + 1))):
            self.add_wall_decal(0.9, 2.05, (0.0, 0.0), lambda c, n: self.scene.add_decal(self.fresh(door), c, n, 0.9, 2.05))
        for _ in range(n_posters):
            w, h = float(self.rng.uniform(0.45, 0.7)), float(self.rng.uniform(0.6, 0.95))
            self.add_wall_decal(w, h, (0.3, 1.2), lambda c, n: self.scene.add_decal(self.fresh(poster), c, n, w, h))
        for _ in range(n_wall_markers):
            self.add_wall_marker()
        self.scene.fb_target = fb_point
        return self.scene


_MATERIALS = {
    "wall-a": painted_wall, "wall-b": painted_wall, "wood": wood, "metal": metal, "cardboard": cardboard,
    "books": books, "fabric": dark_fabric, "foliage": foliage, "plastic-bin": plastic,
    "plastic-black": lambda rng: plastic(rng, rgb=[0.05, 0.05, 0.06]),
    "plastic-gas": lambda rng: plastic(rng, rgb=rng.choice([[0.15, 0.45, 0.2], [0.55, 0.55, 0.6], [0.1, 0.2, 0.5]])),
    "plastic-pot": lambda rng: plastic(rng, rgb=[0.62, 0.32, 0.18]),
    "plastic-drum": lambda rng: plastic(rng, rgb=[0.1, 0.3, 0.65]),
    "cone": lambda rng: plastic(rng, rgb=[0.9, 0.32, 0.05], bands=True),
}


# ----------------------------------------------------------------------------------------------- objects
def _cardboard_stack(b: _RoomBuilder, wall: int, s: float) -> bool:
    """One to three cardboard boxes stacked against a wall (markers on some)."""
    width = float(b.rng.uniform(0.4, 0.65))
    depth = float(b.rng.uniform(0.35, 0.6))
    heights = b.rng.uniform(0.25, 0.45, int(b.rng.integers(1, 4)))
    if not b.claim(wall, s, width, depth, float(heights.sum())):
        return False
    z = 0.0
    for k, h in enumerate(heights):
        shrink = 0.04 * k
        b.wall_box(wall, s + shrink, width - 2 * shrink, depth - 2 * shrink, z, float(h), b.material("cardboard"))
        z += float(h)
    if b.rng.random() < 0.5:
        b.marker_on_front(wall, s + width / 2, depth, float(heights[0]) / 2, min(width, float(heights[0])) * 0.6)
    return True


def _tall_cabinet(b: _RoomBuilder, wall: int, s: float) -> bool:
    width, depth, height = float(b.rng.uniform(0.8, 1.0)), 0.45, float(b.rng.uniform(1.8, 2.0))
    if not b.claim(wall, s, width, depth, height):
        return False
    b.wall_box(wall, s, width, depth, 0.0, height, b.material("metal"))
    if b.rng.random() < 0.6:
        b.marker_on_front(wall, s + width / 2, depth, float(b.rng.uniform(0.35, 0.9)), 0.22)
    return True


def _bookshelf(b: _RoomBuilder, wall: int, s: float) -> bool:
    width, depth, height = float(b.rng.uniform(0.8, 1.2)), 0.32, float(b.rng.uniform(1.5, 2.0))
    if not b.claim(wall, s, width, depth, height):
        return False
    b.wall_box(wall, s, width, depth, 0.0, height, b.material("wood"), front=b.material("books"))
    return True


def _desk(b: _RoomBuilder, wall: int, s: float) -> bool:
    """A desk: top slab, a drawer pedestal at one end, a side panel at the other, often a monitor box on top."""
    width, depth = float(b.rng.uniform(1.2, 1.6)), 0.7
    if not b.claim(wall, s, width, depth, 0.73):
        return False
    top_mat, body = b.material("wood"), b.material("metal")
    b.wall_box(wall, s, width, depth, 0.70, 0.03, top_mat)
    left = b.rng.random() < 0.5
    ped = 0.42
    b.wall_box(wall, s if left else s + width - ped, ped, depth - 0.05, 0.0, 0.70, body)
    b.wall_box(wall, s + width - 0.03 if left else s, 0.03, depth - 0.05, 0.0, 0.70, top_mat)
    if b.rng.random() < 0.7:
        b.wall_box(wall, s + width / 2 - 0.28, 0.56, 0.06, 0.73, 0.36, b.material("plastic-black"), inset=0.1)
    b.marker_on_front(wall, s + (ped / 2 if left else width - ped / 2), depth - 0.05, 0.35, 0.2)
    return True


def _bench(b: _RoomBuilder, wall: int, s: float) -> bool:
    """A lab bench: cabinet body under a worktop that overhangs a little."""
    width, depth = float(b.rng.uniform(1.5, 2.0)), 0.75
    if not b.claim(wall, s, width, depth, 0.92):
        return False
    b.wall_box(wall, s, width, 0.7, 0.0, 0.88, b.material("metal"))
    b.wall_box(wall, s, width, depth, 0.88, 0.04, b.material("wood"))
    b.marker_on_front(wall, s + width * float(b.rng.uniform(0.25, 0.75)), 0.7, 0.45, 0.22)
    return True


def _rack(b: _RoomBuilder, wall: int, s: float) -> bool:
    """A warehouse rack: stored goods behind two shelf beams, between two uprights."""
    width, depth, height = float(b.rng.uniform(1.8, 2.4)), 0.8, float(b.rng.uniform(2.0, 2.8))
    if not b.claim(wall, s, width, depth, height):
        return False
    steel = b.material("metal")
    b.wall_box(wall, s + 0.08, width - 0.16, depth - 0.1, 0.0, height - 0.2, b.material("cardboard"))
    for upright in (s, s + width - 0.08):
        b.wall_box(wall, upright, 0.08, depth, 0.0, height, steel)
    for beam in (float(b.rng.uniform(0.5, 0.8)), float(b.rng.uniform(1.3, 1.7))):
        b.wall_box(wall, s + 0.08, width - 0.16, 0.06, beam, 0.1, steel, inset=depth - 0.06)
    b.marker_on_front(wall, s + width / 2, depth - 0.1, 0.3, 0.2)
    return True


def _pallet(b: _RoomBuilder, wall: int, s: float) -> bool:
    width, depth = 1.2, 1.0
    top = 0.14
    if not b.claim(wall, s, width, depth, 1.0):
        return False
    b.wall_box(wall, s, width, depth, 0.0, top, b.material("wood"))
    z = top
    for h in b.rng.uniform(0.3, 0.5, int(b.rng.integers(1, 3))):
        b.wall_box(wall, s + 0.05, width - 0.1, depth - 0.1, z, float(h), b.material("cardboard"))
        z += float(h)
    return True


def _gas_cylinders(b: _RoomBuilder, wall: int, s: float) -> bool:
    n = int(b.rng.integers(2, 4))
    width, depth = n * 0.25 + 0.05, 0.3
    if not b.claim(wall, s, width, depth, 1.45):
        return False
    mat = b.material("plastic-gas")
    w = b.walls[wall]
    for k in range(n):
        xy = w.origin + w.along * (s + 0.15 + 0.25 * k) + w.normal * 0.15
        b.scene.primitives.append(Frustum([xy[0], xy[1], 0.65], 0.65, 0.11, 0.11, (mat,)))
        b.scene.primitives.append(Frustum([xy[0], xy[1], 1.37], 0.07, 0.11, 0.04, (b.material("metal"),)))
    return True


def _cone(b: _RoomBuilder) -> None:
    spot = b.free_spot(0.28)  # the square base, turned, reaches 0.19·√2
    if spot is None:
        return
    h = float(b.rng.uniform(0.45, 0.7))
    cone = b.material("cone")
    base = Box([spot[0], spot[1], 0.015], [0.19, 0.19, 0.015], (cone,), yaw=float(b.rng.uniform(0, 1.5)))
    b.scene.primitives.append(base)
    b.scene.primitives.append(Frustum([spot[0], spot[1], 0.03 + h / 2], h / 2, 0.16, 0.025, (cone,)))


def _bin(b: _RoomBuilder) -> None:
    spot = b.free_spot(0.18)
    if spot is not None:
        b.scene.primitives.append(Frustum([spot[0], spot[1], 0.19], 0.19, 0.13, 0.16, (b.material("plastic-bin"),)))


def _plant(b: _RoomBuilder) -> None:
    spot = b.free_spot(0.3)
    if spot is None:
        return
    b.scene.primitives.append(Frustum([spot[0], spot[1], 0.18], 0.18, 0.14, 0.18, (b.material("plastic-pot"),)))
    h = float(b.rng.uniform(0.5, 0.9))
    b.scene.primitives.append(Frustum([spot[0], spot[1], 0.36 + h / 2], h / 2, 0.28, 0.08, (b.material("foliage"),)))


def _chair(b: _RoomBuilder) -> None:
    spot = b.free_spot(0.3)
    if spot is None:
        return
    b.scene.primitives.append(Frustum([spot[0], spot[1], 0.24], 0.2, 0.03, 0.03, (b.material("metal"),)))
    b.scene.primitives.append(Frustum([spot[0], spot[1], 0.48], 0.045, 0.25, 0.25, (b.material("fabric"),)))


def _free_box(b: _RoomBuilder) -> None:
    spot = b.free_spot(0.4)
    if spot is None:
        return
    size = b.rng.uniform(0.3, 0.55, 3)
    b.scene.primitives.append(Box([spot[0], spot[1], size[2] / 2], size / 2, (b.material("cardboard"),),
                                  yaw=float(b.rng.uniform(0, np.pi))))


def _barrel(b: _RoomBuilder) -> None:
    spot = b.free_spot(0.32)
    if spot is not None:
        b.scene.primitives.append(Frustum([spot[0], spot[1], 0.44], 0.44, 0.29, 0.29, (b.material("plastic-drum"),)))


def _fill_walls(b: _RoomBuilder, items, weights, reserve: int) -> None:
    """Walk along every wall, placing items with random gaps where the floor plan is free, leaving `reserve`
    primitives of the MAX_PRIMITIVES budget for the decals still to come."""
    weights = np.asarray(weights, np.float64) / np.sum(weights)
    budget = MAX_PRIMITIVES - reserve - _LARGEST_ITEM
    for wall in b.rng.permutation(4):
        s = float(b.rng.uniform(0.05, 0.6))
        while s < b.walls[wall].length - 0.4 and len(b.scene.primitives) <= budget:
            item = items[int(b.rng.choice(len(items), p=weights))]
            if item(b, int(wall), s):
                s = b.wall_items[-1][2] + float(b.rng.uniform(0.1, 0.9))
            else:
                s += 0.35


def _fb_target(b: _RoomBuilder, width: float, depth: float, height: float) -> tuple[int, float]:
    """Claim the FB target's footprint against the wall facing the drive area and keep its corridor free;
    returns the wall and the target's start along it."""
    wall, s_centre = b.fb_wall()
    s0 = s_centre - width / 2
    b.reserve_corridor(wall, s_centre, depth)
    if not b.claim(wall, s0, width, depth, height):
        raise RuntimeError(f"{b.scene.name}: no room for the FB target")  # a layout bug, not a user error
    return wall, s0


def _office(name: str, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    size = (float(rng.uniform(6.0, 8.0)), float(rng.uniform(5.5, 7.5)), float(rng.uniform(2.6, 3.0)))
    b = _RoomBuilder(name, seed, size, carpet(rng), ceiling_tiles(rng))
    width, depth, height = 0.9, 0.45, 0.8
    wall, s0 = _fb_target(b, width, depth, height)
    b.wall_box(wall, s0, width, depth, 0.0, height, b.material("wood"))
    b.wall_box(wall, s0 + 0.2, 0.5, 0.4, height, 0.3, b.material("plastic-black"), inset=0.03)
    b.marker_on_front(wall, s0 + width / 4, depth, 0.4, 0.2)
    b.marker_on_front(wall, s0 + 3 * width / 4, depth, 0.4, 0.2)
    fb = b.front_point(wall, s0 + width / 2, depth, 0.4)
    for add in (_chair, _chair, _plant, _bin, _free_box):
        add(b)
    n_posters = int(b.rng.integers(3, 6))
    _fill_walls(b, [_desk, _tall_cabinet, _bookshelf, _cardboard_stack], [3, 2, 2, 1], reserve=n_posters + 6 + _DOORS_MAX)
    b.add_wall_decal(1.2, 0.9, (0.9, 1.1), lambda c, n: b.scene.add_decal(b.fresh(whiteboard), c, n, 1.2, 0.9))
    return b.finish(fb, n_posters=n_posters, n_wall_markers=5)


def _lab(name: str, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    size = (float(rng.uniform(7.0, 9.0)), float(rng.uniform(6.0, 8.0)), float(rng.uniform(2.8, 3.2)))
    b = _RoomBuilder(name, seed, size, concrete(rng), ceiling_tiles(rng))
    width, depth, height = 1.0, 0.5, 1.0
    wall, s0 = _fb_target(b, width, depth, height)
    b.wall_box(wall, s0, width, depth, 0.0, height, b.material("metal"))
    b.marker_on_front(wall, s0 + width / 2, depth, 0.45, 0.22)
    fb = b.front_point(wall, s0 + width / 2, depth, 0.45)
    for add in (_cone, _cone, _bin, _chair, _free_box, _plant):
        add(b)
    n_posters = int(b.rng.integers(3, 6))
    _fill_walls(b, [_bench, _tall_cabinet, _gas_cylinders, _cardboard_stack], [3, 2, 1, 1], reserve=n_posters + 5 + _DOORS_MAX)
    return b.finish(fb, n_posters=n_posters, n_wall_markers=5)


def _warehouse(name: str, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    size = (float(rng.uniform(8.0, 11.0)), float(rng.uniform(7.0, 10.0)), float(rng.uniform(3.5, 4.5)))
    b = _RoomBuilder(name, seed, size, concrete(rng), metal(rng))
    width, depth = 1.2, 1.0
    wall, s0 = _fb_target(b, width, depth, 1.0)
    b.wall_box(wall, s0, width, depth, 0.0, 0.14, b.material("wood"))
    b.wall_box(wall, s0 + 0.1, 1.0, 0.8, 0.14, 0.7, b.material("cardboard"), inset=0.1)
    b.marker_on_front(wall, s0 + width / 2, 0.9, 0.45, 0.22)
    fb = b.front_point(wall, s0 + width / 2, 0.9, 0.45)
    for add in (_cone, _cone, _cone, _barrel, _barrel, _free_box, _free_box):
        add(b)
    n_posters = int(b.rng.integers(2, 5))
    _fill_walls(b, [_rack, _pallet, _cardboard_stack], [3, 2, 2], reserve=n_posters + 6 + _DOORS_MAX)
    return b.finish(fb, n_posters=n_posters, n_wall_markers=6)


_BUILDERS = {"office": _office, "lab": _lab, "warehouse": _warehouse}
