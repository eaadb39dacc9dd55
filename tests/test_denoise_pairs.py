"""datasets.pairs: colour warped into IR1 through depth and extrinsics, on a synthetic rig with a known scene."""
import cv2
import numpy as np
import pytest

from datasets.camera import Camera
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.pairs import build_pair, pairs_from_frames, project_with_distortion, warp_color_to_ir1
from denoise.synthetic import PlaneScene, render_plane, synthetic_rig, synthetic_sequence

H, W = 240, 320
OCCLUDER = (-0.3, 0.1, -0.2, 0.2, 0.8)  # x0, x1, y0, y1, z in metres (IR1 frame)


def scene_and_views(occluder=OCCLUDER, colour_scale=1.0):
    rig = synthetic_rig(H, W)
    rig.color = rig.color.scaled(colour_scale)
    texture = cv2.GaussianBlur(np.random.default_rng(0).random((480, 640)).astype(np.float32), (0, 0), 3.0)
    scene = PlaneScene(texture, distance=2.0, occluder=occluder)
    albedo_ir, depth_ir = render_plane(scene, rig.ir1, np.eye(4))
    albedo_colour, _ = render_plane(scene, rig.color, rig.T_ir1_color)
    colour = np.repeat(np.round(albedo_colour * 230).astype(np.uint8)[..., None], 3, axis=2)
    depth_mm = np.round(depth_ir * 1000).astype(np.uint16)
    return rig, np.round(albedo_ir * 230), depth_ir, depth_mm, colour


def expected_visibility(rig, depth_ir):
    """Analytic: an IR1 pixel has a target where its surface point is in the colour image and the segment from
    the colour camera's centre to it misses the occluder."""
    vv, uu = np.mgrid[0:H, 0:W].astype(float)
    points = rig.ir1.backproject(np.stack([uu.ravel(), vv.ravel()], 1), depth_ir.ravel())
    centre = rig.T_ir1_color[:3, 3]
    x0, x1, y0, y1, z = OCCLUDER
    s = (z - centre[2]) / (points[:, 2] - centre[2])
    crossing = centre + (points - centre) * s[:, None]
    behind_occluder = (points[:, 2] > z + 1e-6) & (s > 0) & (s < 1)
    blocked = behind_occluder & (crossing[:, 0] >= x0) & (crossing[:, 0] <= x1) & \
        (crossing[:, 1] >= y0) & (crossing[:, 1] <= y1)
    T = np.linalg.inv(rig.T_ir1_color)
    uv = rig.color.project(points @ T[:3, :3].T + T[:3, 3])
    in_view = (uv[:, 0] >= 0) & (uv[:, 0] <= rig.color.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= rig.color.height - 1)
    return (in_view & ~blocked).reshape(H, W), blocked.reshape(H, W), in_view.reshape(H, W)


def test_warped_colour_matches_what_ir1_sees():
    rig, expected, depth_ir, depth_mm, colour = scene_and_views()
    target, mask = warp_color_to_ir1(colour, depth_mm, rig)
    assert target.shape == (H, W) and target.dtype == np.uint8 and mask.dtype == bool
    error = np.abs(target.astype(float) - expected)[mask]
    assert error.mean() < 1.0 and np.percentile(error, 99) < 4
    # a warp that ignored the extrinsics would be off by the parallax: check the test can tell
    naive = cv2.resize(cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY), (W, H)).astype(float)
    assert np.abs(naive - expected)[mask].mean() > 5 * error.mean()


@pytest.mark.parametrize("colour_scale", [1.0, 3.0])  # 3.0: a colour camera of 9× IR1's pixels per area
def test_mask_excludes_occluded_and_out_of_view_pixels(colour_scale):
    rig, _, depth_ir, depth_mm, colour = scene_and_views(colour_scale=colour_scale)
    _, mask = warp_color_to_ir1(colour, depth_mm, rig)
    visible, blocked, in_view = expected_visibility(rig, depth_ir)
    assert blocked.sum() > 500 and (~in_view).sum() > 500  # the scene exercises both cases
    # allow a band of 2 pixels along depth edges, where the z-buffer's min filter is conservative
    jumps = cv2.morphologyEx(depth_ir, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0.1
    inner = ~cv2.dilate(jumps.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert inner.mean() > 0.95
    assert not np.any(mask & blocked & inner)
    assert not np.any(mask & ~in_view)
    assert (mask == visible)[inner].mean() > 0.995


def test_invalid_depth_has_no_target():
    rig, _, _, depth_mm, colour = scene_and_views(occluder=None)
    depth_mm[50:70, 100:200] = 0
    _, mask = warp_color_to_ir1(colour, depth_mm, rig)
    assert not mask[50:70, 100:200].any() and mask[100:120, 100:200].all()


def test_distortion_models():
    cam = Camera(100, 80, 90.0, 90.0, 50.0, 40.0, "plumb_bob", (0.1, -0.05, 0.001, 0.002, 0.0))
    points = np.array([[0.2, -0.1, 1.0], [0.0, 0.0, 2.0], [-0.3, 0.25, 1.5]])
    x, y = points[:, 0] / points[:, 2], points[:, 1] / points[:, 2]
    r2 = x * x + y * y
    k1, k2, p1, p2, _ = cam.distortion
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    expected = np.stack([cam.fx * xd + cam.cx, cam.fy * yd + cam.cy], axis=1)
    assert np.allclose(project_with_distortion(cam, points), expected, atol=1e-6)
    pinhole = Camera(100, 80, 90.0, 90.0, 50.0, 40.0, "plumb_bob", (0.0,) * 5)
    assert np.allclose(project_with_distortion(pinhole, points), pinhole.project(points))
    with pytest.raises(InputError, match="distortion model"):
        project_with_distortion(Camera(100, 80, 90.0, 90.0, 50.0, 40.0, "mystery", (0.1,)), points)


def test_frames_without_a_pair_are_skipped_and_input_errors_are_clear():
    rig, frames = synthetic_sequence(3, 48, 64, seed=1)
    frames[1].emitter_on = False
    frames[2].depth = None
    assert build_pair(frames[1], rig) is None and build_pair(frames[2], rig) is None
    pairs = list(pairs_from_frames(frames, rig))
    assert len(pairs) == 1 and pairs[0].ir is frames[0].ir and pairs[0].mask.mean() > 0.5
    wrong = Frame(t=0.0, ir=frames[0].ir, depth=np.zeros((10, 10), np.uint16), color=frames[0].color)
    with pytest.raises(InputError, match="aligned to IR1"):
        build_pair(wrong, rig)
    rig.color = None
    with pytest.raises(InputError, match="no colour camera"):
        build_pair(frames[0], rig)
