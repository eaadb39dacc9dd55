"""The scene library: reserved test scenes, layouts from seeds, the drive area, the FB target, materials, markers."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from datasets.errors import InputError
from datasets.sim.lighting import lighting_preset
from datasets.sim.materials import ARUCO_TOTAL_MODULES, aruco_material
from datasets.sim.raycast import Hits, cast_rays, surface
from datasets.sim.render import Renderer
from datasets.sim.rig import d455_rig, look_at
from datasets.sim.scene import Box
from datasets.sim.scenes import (SCENE_NAMES, TEST_SCENES, TRAINING_SCENES, flat_wall_scene, make_scene,
                                 require_training_scene, wall_view_pose)

SCENES = {name: make_scene(name) for name in SCENE_NAMES}


def test_test_scenes_are_reserved():
    assert set(TEST_SCENES) == {"test-office", "test-lab", "test-warehouse"}
    assert not set(TEST_SCENES) & set(TRAINING_SCENES)
    assert len(TRAINING_SCENES) >= 6
    for name in TEST_SCENES:
        with pytest.raises(InputError, match="reserved"):
            require_training_scene(name)
    with pytest.raises(InputError, match="unknown"):
        require_training_scene("office-99")
    with pytest.raises(InputError, match="unknown"):
        make_scene("kitchen-1")
    assert require_training_scene("office-1") == "office-1"


def test_scenes_are_deterministic_and_distinct():
    again = make_scene("lab-2")
    first = SCENES["lab-2"]
    assert len(again.primitives) == len(first.primitives)
    assert [m.marker_id for m in again.markers] == [m.marker_id for m in first.markers]
    for a, b in zip(again.primitives, first.primitives):
        assert np.array_equal(a.aabb[0], b.aabb[0]) and np.array_equal(a.aabb[1], b.aabb[1])
        assert all(np.array_equal(ma.texture, mb.texture) for ma, mb in zip(a.materials, b.materials))
    layouts = {(tuple(np.round(s.bounds[1], 3)), len(s.primitives), tuple(np.round(s.fb_target, 3)))
               for s in SCENES.values()}
    assert len(layouts) == len(SCENES)
    wall_textures = {SCENES[n].primitives[0].materials[0].texture[:4, :4].tobytes() for n in SCENE_NAMES}
    assert len(wall_textures) == len(SCENES)  # every room has its own texture set


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_scene_contents(name):
    scene = SCENES[name]
    assert 20 <= len(scene.primitives) <= 60
    lo, hi = scene.bounds
    assert np.allclose(lo, 0) and hi[2] >= 2.5 and min(hi[:2]) >= 5.0
    kinds = {m.name.split("-")[0] for p in scene.primitives for m in p.materials}
    assert {"painted", "cardboard", "metal", "poster", "aruco", "plastic"} <= kinds
    assert len(kinds) >= 8
    ids = [m.marker_id for m in scene.markers]
    assert len(ids) >= 6 and len(set(ids)) == len(ids) and all(0 <= i < 50 for i in ids)
    for placement in scene.markers:
        assert np.all(placement.corners >= lo - 1e-6) and np.all(placement.corners <= hi + 1e-6)
    # Spectral disparity: materials whose NIR albedo differs from their visible brightness.
    disparity = [abs(m.texture[..., 3].mean() - m.texture[..., :3].mean()) for p in scene.primitives
                 for m in p.materials]
    assert max(disparity) > 0.25


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_drive_area_is_free(name):
    scene = SCENES[name]
    area = scene.drive_area
    lo, hi = scene.bounds
    c, h = area.centre, area.half_side
    assert 2 * h >= 2.0
    assert np.all(c - h - 0.4 >= lo[:2]) and np.all(c + h + 0.4 <= hi[:2])
    for p in scene.primitives:
        if isinstance(p, Box) and p.inward:
            continue
        plo, phi = p.aabb
        if plo[2] > 0.7:
            continue  # above the drive volume
        gap = np.maximum(np.maximum(c - h - phi[:2], plo[:2] - (c + h)), 0)
        assert gap.max() >= 0.4, f"{name}: a primitive reaches within {gap.max():.2f} m of the drive square"
    # Horizontal rays from inside the square at robot camera height reach its edge plus 0.4 m before any surface.
    for z in (0.3, 0.6):
        for start in (c, c + 0.7 * h * np.array([1.0, -1.0])):
            distance, direction = horizontal_hits(scene, np.array([*start, z]))
            along = np.where(np.abs(direction) < 1e-9, 1e-9, direction)
            exits = np.stack([(c[k] + np.sign(along[k]) * h - start[k]) / along[k] for k in range(2)]).min(0)
            assert np.all(distance >= exits + 0.4 - 1e-3), f"{name}: {np.min(distance - exits):.2f} m"


def horizontal_hits(scene, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances to the first surface along 72 horizontal rays from start, and their world xy directions."""
    delta = np.radians(np.arange(-45.0, 45.0, 5.0))
    local = np.stack([np.tan(delta), np.zeros_like(delta), np.ones_like(delta)]).astype(np.float32)
    distances, directions = [], []
    for quadrant in range(4):
        q = quadrant * np.pi / 2
        T = look_at(start, start + [np.cos(q), np.sin(q), 0.0])
        hits, world = cast_rays(scene, T, local)
        length = np.linalg.norm(world, axis=0)
        distances.append(hits.t * length)
        directions.append(world[:2] / length)
    return np.concatenate(distances), np.concatenate(directions, axis=1)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_fb_target_sits_against_a_wall_with_a_clear_approach(name):
    scene = SCENES[name]
    target = scene.fb_target
    lo, hi = scene.bounds
    assert min(target[0] - lo[0], hi[0] - target[0], target[1] - lo[1], hi[1] - target[1]) < 1.2
    assert 0.2 <= target[2] <= 0.7
    start = np.array([*scene.drive_area.centre, target[2]])
    for offset in (-0.3, 0.0, 0.3):  # a corridor, not just a line of sight
        to_target = target - start
        side = np.cross(to_target, [0, 0, 1.0])
        side /= np.linalg.norm(side)
        eye = start + offset * side
        T = look_at(eye, target + offset * side)
        hits, dirs = cast_rays(scene, T, np.array([[0.0], [0.0], [1.0]], np.float32))
        assert hits.t[0] == pytest.approx(np.linalg.norm(to_target), abs=0.05)
        surf = surface(scene, T[:3, 3], dirs, Hits(hits.t, hits.prim), 1e-3)
        assert surf.normals[:, 0] @ (-to_target / np.linalg.norm(to_target)) > 0.9  # its face looks back at us


def test_renders_from_the_drive_area_show_texture_everywhere():
    scene = SCENES["office-3"]
    rig = d455_rig(0.5)
    renderer = Renderer(scene, rig, lighting_preset("well-lit"), 0)
    c, h = scene.drive_area.centre, scene.drive_area.half_side
    flat_blocks = 0
    total = 0
    for angle in np.linspace(0, 2 * np.pi, 4, endpoint=False):
        eye = [c[0] + 0.5 * h * np.cos(angle), c[1] + 0.5 * h * np.sin(angle), 0.45]
        frame = renderer.render(look_at(eye, [eye[0] + np.cos(angle), eye[1] + np.sin(angle), 0.55]), 0)
        clean = frame.clean.astype(np.float32)
        mean = cv2.blur(clean, (16, 16))[8::16, 8::16]
        sq = cv2.blur(clean * clean, (16, 16))[8::16, 8::16]
        std = np.sqrt(np.maximum(sq - mean * mean, 0))
        flat_blocks += int((std < 1.0).sum())
        total += std.size
        assert frame.depth.any() and frame.markers is not None
    assert flat_blocks / total < 0.1


def test_aruco_texture_decodes_with_its_quiet_zone():
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    texture = aruco_material(23).texture[..., 1]
    assert texture.shape[0] % ARUCO_TOTAL_MODULES == 0
    assert texture[0].min() > 0.8 and texture[:, 0].min() > 0.8  # white quiet zone all round
    image = np.rint(255 * texture).astype(np.uint8)
    _, ids, _ = detector.detectMarkers(image)
    assert ids is not None and ids.ravel().tolist() == [23]


def test_flat_wall_scene_faces_its_view_pose():
    scene = flat_wall_scene(1.7, aruco_material(1))
    hits, dirs = cast_rays(scene, wall_view_pose(), np.array([[0.0], [0.0], [1.0]], np.float32))
    assert hits.t[0] == pytest.approx(1.7)
    assert np.allclose(dirs[:, 0], [0, 1, 0], atol=1e-6)
