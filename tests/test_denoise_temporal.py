"""The temporal term of denoiser training: the landing of pixels in the next frame, the consistency term, the
consecutive-frame crops and training with it."""
import numpy as np
import pytest
import torch

from datasets.errors import InputError
from datasets.frame import Frame
from datasets.trajectory import Trajectory
from denoise.augment import AugmentConfig
from denoise.synthetic import PlaneScene, dot_pattern, dotted_ir, render_plane, synthetic_albedo, synthetic_rig
from denoise.temporal import pixel_grid, scene_flow, temporal_consistency
from denoise.train import TrainConfig, train
from denoise.train_data import Sequence, TemporalCropDataset, load_temporal_sources

torch.set_num_threads(1)


def translation(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def test_landing_on_a_wall_follows_the_camera_and_drops_the_hidden_and_the_outside():
    rig = synthetic_rig(48, 64)
    cam = rig.ir1
    depth = np.full((48, 64), 2.0)
    depth_next = depth.copy()
    depth_next[10:20, 10:20] = 1.0  # something nearer in front of the wall in the next frame
    step = 0.1  # the camera moves 10 cm right: the wall moves fx·0.1/2 px left
    landing, valid = scene_flow(depth, depth_next, cam, np.linalg.inv(translation(step)))
    shift = cam.fx * step / 2.0
    vv, uu = np.mgrid[0:48, 0:64]
    assert np.allclose(landing[..., 0], uu - shift, atol=1e-4) and np.allclose(landing[..., 1], vv, atol=1e-4)
    lands_col = np.rint(uu - shift)
    hidden = (lands_col >= 10) & (lands_col < 20) & (vv >= 10) & (vv < 20)
    assert not valid[hidden].any()
    assert not valid[lands_col < 0].any()
    assert valid[~hidden & (lands_col >= 0)].all()
    depth_missing = depth.copy()
    depth_missing[0, 40] = 0
    assert not scene_flow(depth_missing, depth_next, cam, np.eye(4))[1][0, 40]


def test_consistency_is_zero_for_an_error_that_moves_with_the_scene_and_not_for_one_fixed_in_the_image():
    rng = np.random.default_rng(0)
    size, motion = 32, 3  # the scene moves 3 px left from one crop to the next
    canvas = torch.from_numpy(rng.random((1, 1, size, size + motion)).astype(np.float32))
    error = 0.1 * torch.from_numpy(rng.standard_normal((1, 1, size, size + motion)).astype(np.float32))
    target, target_next = canvas[..., :size], canvas[..., motion:]
    vv, uu = np.mgrid[0:size, 0:size].astype(np.float32)
    landing = np.stack([uu - motion, vv], axis=-1)
    grid = torch.from_numpy(pixel_grid(landing, size))[None]
    valid = torch.from_numpy((landing[..., 0] >= 0)[None, None].astype(np.float32))
    mask_next = torch.ones_like(target)
    moving = temporal_consistency(target + error[..., :size], target_next + error[..., motion:], target,
                                  target_next, mask_next, grid, valid)
    fixed = error[..., :size]
    still = temporal_consistency(target + fixed, target_next + fixed, target, target_next, mask_next, grid, valid)
    assert float(moving) < 1e-5
    assert float(still) > 0.05
    # pixels of the next crop without a target carry no weight
    holes = mask_next.clone()
    holes[..., :, : size // 2] = 0
    assert float(temporal_consistency(target + fixed, target_next + fixed, target, target_next, holes, grid,
                                      valid * 0 + (torch.arange(size) < size // 2).float())) == 0


def moving_camera_sequence(name: str, frames: int = 4, step: float = 0.03, truth: bool = True) -> Sequence:
    """A camera sliding along a textured wall at 2 m, rendered as the bag reader yields it, with its poses."""
    rig = synthetic_rig(96, 128)
    rng = np.random.default_rng(1)
    scene = PlaneScene(synthetic_albedo(192, 256, rng), distance=2.0)
    dots = dot_pattern(96, 128, rng)
    poses, out = [], []
    for k in range(frames):
        T = translation(step * k)
        albedo_ir, depth = render_plane(scene, rig.ir1, T)
        albedo_colour, _ = render_plane(scene, rig.color, T @ rig.T_ir1_color)
        ir = dotted_ir(albedo_ir, dots, 0.05, 0.8, rng)  # the dots ride with the camera
        colour = np.repeat(np.round(albedo_colour * 230).astype(np.uint8)[..., None], 3, axis=2)
        out.append(Frame(t=k / 10.0, ir=ir, depth=np.round(depth / rig.depth_scale).astype(np.uint16),
                         color=colour, emitter_on=True, index=k))
        poses.append(T)
    gt = Trajectory(np.arange(frames) / 10.0, np.array(poses))
    return Sequence(name, rig, lambda: out, (lambda: gt) if truth else (lambda: None))


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_consecutive_crops_hold_the_same_scene_where_the_grid_says(scale):
    sources = load_temporal_sources(moving_camera_sequence("wall"), every=1, image_scale=scale)
    assert len(sources) == 3  # every frame with the one after it
    data = TemporalCropDataset(sources, 32, 0, AugmentConfig(), crops_per_frame=3)
    for i in range(len(data)):
        item = {k: v[None] for k, v in data[i].items()}
        zero = torch.zeros_like(item["target"])
        assert float(item["valid"].mean()) > 0.5
        # the targets themselves agree under the landing: the term of a perfect output is ~0 ...
        warped = temporal_consistency(item["target"], item["target_next"], zero, zero, item["mask_next"],
                                      item["grid"], item["valid"])
        # ... and they do not where the grid is 2 px off
        off = item["grid"] + torch.tensor([2.0 * 2 / 31, 0.0])
        wrong = temporal_consistency(item["target"], item["target_next"], zero, zero, item["mask_next"], off,
                                     item["valid"])
        assert float(warped) < 0.02 and float(wrong) > 3 * float(warped)


def test_every_nth_frame_pairs_with_the_frame_after_it():
    sources = load_temporal_sources(moving_camera_sequence("wall", frames=5), every=2)
    assert len(sources) == 2  # frames 0→1 and 2→3; frame 4 has no successor


def test_training_with_the_temporal_term_and_its_errors(tmp_path):
    config = TrainConfig(model="clear-ir", out_dir=str(tmp_path / "t"), epochs=1, batch_size=2, crop=32,
                         crops_per_frame=2, temporal_weight=1.0)
    result = train(config, [moving_camera_sequence("a")], [moving_camera_sequence("b")], command="test")
    assert np.isfinite(result.best_val_loss) and result.weights.is_file()
    with pytest.raises(InputError, match="a: the temporal term needs ground-truth poses"):
        train(TrainConfig(**{**config.__dict__, "out_dir": str(tmp_path / "u")}),
              [moving_camera_sequence("a", truth=False)], [moving_camera_sequence("b")])
    with pytest.raises(InputError, match="--temporal-weight"):
        train(TrainConfig(**{**config.__dict__, "model": "zero-dce", "out_dir": str(tmp_path / "v")}),
              [moving_camera_sequence("a")], [moving_camera_sequence("b")])
