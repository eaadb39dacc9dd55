"""ir-fusion (denoise.fusion) and the fills it uses (denoise.fill): a fill that keeps depth edges, samples of several
frames moved by depth odometry, and the fallbacks without depth or alignment."""
import numpy as np
import pytest

from denoise.evaluation import fit_gain_offset, ssim
from denoise.fill import depth_fill, gauss_fill
from denoise.fusion import CARRY, CARRY_INTERVAL_S, DotFusion, splat
from denoise.registry import make_denoiser
from denoise.synthetic import PlaneScene, dot_pattern, dotted_ir, render_plane, synthetic_albedo, synthetic_rig


def forward(z: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = z
    return T


def test_the_depth_fill_keeps_a_depth_edge_the_plain_fill_blurs():
    h, w = 64, 96
    depth = np.where(np.arange(w)[None, :] < w // 2, 1.0, 3.0).repeat(h, axis=0).astype(np.float32)
    truth = np.where(depth < 2, 200.0, 40.0).astype(np.float32)
    counts = np.zeros((h, w), np.float32)
    counts[::5, ::5] = 1.0
    values = truth * counts
    edge = (slice(None), slice(w // 2 - 3, w // 2 + 3))
    plain_error = np.abs(gauss_fill(values, counts, 3.0) - truth)[edge].mean()
    depth_error = np.abs(depth_fill(values, counts, depth, depth * (counts > 0), 3.0) - truth)[edge].mean()
    assert depth_error < 0.2 * plain_error
    assert depth_error < 5.0


def test_splat_keeps_samples_on_the_surface_the_frame_sees():
    rig = synthetic_rig(48, 64)
    depth = np.full((48, 64), 2.0)
    points = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [50.0, 0.0, 2.0]])
    sums, counts, depths = splat(points, np.array([10.0, 20.0, 30.0, 40.0]), rig.ir1, depth)
    assert counts.sum() == 1 and sums.sum() == 10.0 and depths.sum() == 2.0  # occluded, behind, outside: dropped


def wall_with_box(frames: int, step: float = 0.04):
    """A dark room: a textured wall at 2 m and a box at 1.4 m, the camera driving toward them (fronto-parallel planes
    constrain depth odometry along the optical axis only) under dots that ride with it. Yields (dotted IR, depth
    metres, albedo)."""
    rig = synthetic_rig(120, 160)
    rng = np.random.default_rng(4)
    scene = PlaneScene(synthetic_albedo(240, 320, rng), distance=2.0, occluder=(-0.4, 0.1, -0.3, 0.2, 1.4))
    dots = dot_pattern(120, 160, rng)
    out = []
    for k in range(frames):
        albedo, depth = render_plane(scene, rig.ir1, forward(step * k))
        out.append((dotted_ir(albedo, dots, 0.01, 1.0, rng), depth.astype(np.float64),
                    np.round(albedo * 230).astype(np.uint8)))
    return rig, out


def test_fused_frames_show_the_scene_better_than_one_frame():
    rig, frames = wall_with_box(6)
    fused, single = DotFusion(frames=6, carry=0.0), DotFusion(frames=1, carry=0.0)
    for ir, depth, albedo in frames:
        many, one = fused.denoise_view(ir, depth, rig.ir1), single.denoise_view(ir, depth, rig.ir1)
    assert len(fused._history) == 6  # every alignment held
    valid = depth > 0
    score = lambda image: ssim(fit_gain_offset(image, albedo, valid), albedo, valid)  # noqa: E731
    assert score(many) > score(one) + 0.05


def test_without_depth_or_alignment_the_history_restarts():
    rig, frames = wall_with_box(3)
    fusion = make_denoiser("ir-fusion")
    for ir, depth, _ in frames[:2]:
        fusion.denoise_view(ir, depth, rig.ir1)
    assert len(fusion._history) == 2
    ir = frames[2][0]
    assert fusion.denoise_view(ir, None, rig.ir1).shape == ir.shape and fusion._history == []
    fusion.denoise_view(ir, frames[2][1], rig.ir1)
    fusion.denoise_view(ir, np.full_like(frames[2][1], 0.5), rig.ir1)  # a flat wall 1.5 m nearer: no alignment
    assert len(fusion._history) == 1
    fusion.reset()
    assert fusion._history == []


@pytest.mark.parametrize("image", [np.zeros((0, 4), np.uint8), np.zeros((8, 8), np.float32)])
def test_bad_images_are_input_errors(image):
    from datasets.errors import InputError

    with pytest.raises(InputError):
        DotFusion().denoise_view(image, np.ones((8, 8)), synthetic_rig(8, 8).ir1)


def test_the_flat_field_learns_each_dots_own_brightness():
    """Dots of their own brightness at fixed pixels over a scene whose brightness changes from frame to frame: the
    flattened values lose the dots' pattern and keep the scene's change."""
    rng = np.random.default_rng(5)
    rows, cols = (g.ravel() for g in np.mgrid[3:60:7, 3:80:7])  # one peak pixel a dot, 7 px apart
    own = rng.uniform(0.3, 1.0, len(rows))
    fusion = DotFusion()
    for _ in range(20):
        scene = rng.uniform(0.5, 1.5)
        flat = fusion._flattened(rows, cols, own * scene, (60, 80))
    spread = lambda v: v.std() / v.mean()  # noqa: E731
    assert spread(flat) < 0.25 * spread(own)
    assert abs(np.median(flat) / np.median(own * scene) - 1) < 0.05  # the frame's brightness is kept


def test_the_carried_share_keeps_a_surfaces_look_from_frame_to_frame():
    """A camera at rest whose dots flicker (new sensor noise each frame): the running average changes less from
    frame to frame than the plain fill, and shows the scene at least as well."""
    rig, frames = wall_with_box(6, step=0.0)
    outputs = {}
    for carry in (0.0, CARRY):
        fusion, out = DotFusion(carry=carry), []
        for ir, depth, _ in frames:
            out.append(fusion.denoise_view(ir, depth, rig.ir1).astype(np.float64))
        outputs[carry] = out
    albedo, valid = frames[-1][2], frames[-1][1] > 0
    change = {c: np.mean([np.abs(b - a)[valid].mean() for a, b in zip(o, o[1:])]) for c, o in outputs.items()}
    assert change[CARRY] < 0.6 * change[0.0]
    score = lambda image: ssim(fit_gain_offset(image, albedo, valid), albedo, valid)  # noqa: E731
    assert score(outputs[CARRY][-1]) > score(outputs[0.0][-1]) - 0.02


def test_the_carried_share_is_measured_in_time_not_frames():
    """At the 5 fps it was tuned at the stamps change nothing; at 30 Hz a frame keeps CARRY ** (1/6) of the last
    output, so the running average spans the same seconds of the scene at any frame rate."""
    rig, frames = wall_with_box(4, step=0.0)
    plain, stamped = DotFusion(), DotFusion()
    for i, (ir, depth, _) in enumerate(frames):
        a = plain.denoise_view(ir, depth, rig.ir1)
        b = stamped.denoise_view(ir, depth, rig.ir1, t=10.0 + i * CARRY_INTERVAL_S)
        assert np.array_equal(a, b)
    fusion = DotFusion()
    shares = [fusion._carry_share(t) for t in (5.0, 5.0 + 1 / 30, 5.0 + 2 / 30, 6.0)]
    assert shares[0] == CARRY and shares[1] == pytest.approx(CARRY ** (1 / 6)) == shares[2]
    assert shares[3] == pytest.approx(CARRY ** ((1 - 2 / 30) / CARRY_INTERVAL_S))  # a gap keeps little
