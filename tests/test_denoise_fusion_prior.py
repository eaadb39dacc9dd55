"""CLEAR-IR on ir-fusion's image (denoise.fusion_prior, ClearIRConfig.fused_input): an untrained network that
answers with the fusion, the denoiser that feeds it the recording's depth, its ONNX export, the training inputs and
a training run."""
import dataclasses

import numpy as np
import pytest
import torch

from datasets.errors import InputError
from datasets.pairs import pairs_from_frames
from denoise.ambient import is_lit
from denoise.fusion import DotFusion
from denoise.fusion_prior import fused_images
from denoise.onnx_runtime import OnnxModel, onnxruntime_available
from denoise.registry import make_denoiser
from denoise.synthetic import dot_pattern, dotted_ir
from denoise.train import TrainConfig, train
from denoise.train_data import CropDataset, CropSource, load_sources
from denoise.weights import build_model, load_weights, save_weights, with_prior
from tests.test_denoise_fusion import wall_with_box
from tests.test_denoise_train import sequence

torch.set_num_threads(1)


def fusion_weights(path, residual_std: float = 0.0):
    torch.manual_seed(0)
    model = with_prior(build_model("clear-ir"), 0.5, "fusion")
    if residual_std:
        torch.nn.init.normal_(model.head[2].weight, std=residual_std)
    model.config = dataclasses.replace(model.config, exposure_mean=0.35, exposure_clip=99.5)
    save_weights(path, "clear-ir", model)
    return path


def test_an_untrained_fusion_network_outputs_its_last_input_channel():
    model = with_prior(build_model("clear-ir"), 0.5, "fusion").eval()
    assert model.config.fused_input and not model.config.prior
    x = torch.rand(2, 2, 32, 48)
    with torch.no_grad():
        assert torch.allclose(model(x), x[:, 1:], atol=1e-6)
    with pytest.raises(InputError, match="already have a fusion prior"):
        with_prior(model, 0.5, "classical")


def test_the_denoiser_feeds_the_network_the_fusion_of_the_recordings_frames(tmp_path):
    rig, frames = wall_with_box(4)
    denoiser = make_denoiser("clear-ir", fusion_weights(tmp_path / "f.pt"), backend="torch")
    assert denoiser.uses_depth
    reference = DotFusion()
    for ir, depth, _ in frames:  # a zero residual: the output is the fusion's, frame by frame
        out = denoiser.denoise_view(ir, depth, rig.ir1)
        expected = reference.denoise_view(ir, depth, rig.ir1)
        assert np.abs(out.astype(int) - expected).max() <= 1
    denoiser.reset()  # a new recording: the fusion's history goes with it
    assert not denoiser.fusion._history



def test_a_frame_without_depth_goes_to_the_papers_one_frame_network_with_one_warning(tmp_path, capsys):
    rig, frames = wall_with_box(3)
    denoiser = make_denoiser("clear-ir", fusion_weights(tmp_path / "f.pt"), backend="torch")
    paper = make_denoiser("clear-ir", backend="torch")  # the shipped one-frame network
    ir, depth, _ = frames[0]
    denoiser.denoise_view(ir, depth, rig.ir1)
    assert denoiser.fusion._history
    for image in (frames[1][0], frames[2][0]):
        assert np.array_equal(denoiser.denoise_view(image, None, rig.ir1), paper(image))
    assert not denoiser.fusion._history  # a gap in the depth ends the fused history
    assert np.array_equal(denoiser(ir), paper(ir))  # an image alone: the same
    assert capsys.readouterr().err.count("without aligned depth") == 1



def test_a_lit_frame_goes_to_the_papers_one_frame_network_and_ends_the_fused_history(tmp_path, capsys):
    """Ambient light shows the scene whole between the dots: the fused samples would only replace it."""
    rig, frames = wall_with_box(2)
    denoiser = make_denoiser("clear-ir", fusion_weights(tmp_path / "f.pt"), backend="torch")
    paper = make_denoiser("clear-ir", backend="torch")
    ir, depth, albedo = frames[0]
    dark_out = denoiser.denoise_view(ir, depth, rig.ir1)
    assert denoiser.fusion._history and not np.array_equal(dark_out, paper(ir))
    lit = dotted_ir(albedo / 230.0, dot_pattern(*ir.shape, np.random.default_rng(1)), 1.0, 0.35,
                    np.random.default_rng(2))
    assert is_lit(lit) and not is_lit(ir)
    for _ in range(2):
        assert np.array_equal(denoiser.denoise_view(lit, depth, rig.ir1), paper(lit))
    assert not denoiser.fusion._history  # the lights went on: the history restarts when they go out
    denoiser.denoise_view(frames[1][0], frames[1][1], rig.ir1)
    assert len(denoiser.fusion._history) == 1
    assert capsys.readouterr().err.count("lit frames") == 1

@pytest.mark.skipif(not onnxruntime_available(), reason="onnxruntime not installed")
def test_the_fusion_network_exports_to_onnx_with_the_same_output(tmp_path):
    model = load_weights(fusion_weights(tmp_path / "f.pt", residual_std=0.1), "clear-ir").eval()
    x = torch.rand(1, 2, 48, 64)
    with torch.no_grad():
        assert torch.allclose(OnnxModel(model, 2)(x), model(x), atol=1e-4)


def test_training_inputs_carry_the_fusion_at_its_own_brightness():
    recording = sequence("a", 1)
    sources = load_sources(recording, True, exposure_mean=0.35, fused=True)
    pairs = list(pairs_from_frames(recording.frames(), recording.rig))
    expected = fused_images([(p.ir, p.depth_m) for p in pairs], recording.rig.ir1)
    assert len(sources) == len(pairs) > 1
    for source, pair, fused in zip(sources, pairs, expected):  # the fusion of the whole recording, frame by frame
        assert source.fixed_channels == 1 and source.input.shape[2] == 2
        assert np.array_equal(source.input[..., 0], pair.ir) and np.array_equal(source.input[..., 1], fused)
    assert not np.array_equal(expected[-1], DotFusion()(pairs[-1].ir))  # the last frame's fusion used the others
    source = CropSource(np.full((40, 40, 2), 100, np.uint8), np.full((40, 40), 100, np.uint8),
                        np.ones((40, 40), bool), gain=2.0, fixed_channels=1)
    item = CropDataset([source], 32, seed=0, augment=None)[0]
    assert np.allclose(item["input"][0], 200 / 255) and np.allclose(item["input"][1], 100 / 255)


def test_training_with_the_fusion_prior_writes_a_fusion_network(tmp_path):
    base = dict(out_dir=str(tmp_path / "run"), epochs=1, batch_size=2, crop=32, crops_per_frame=1)
    result = train(TrainConfig(model="clear-ir", prior="fusion", **base), [sequence("a", 1), sequence("b", 2)],
                   [sequence("c", 3)])
    trained = load_weights(result.weights, "clear-ir")
    assert trained.config.fused_input and trained.config.exposure_clip == 99.5
    with pytest.raises(InputError, match="--prior fusion and --temporal-weight"):
        train(TrainConfig(model="clear-ir", prior="fusion", temporal_weight=1.0,
                          **{**base, "out_dir": str(tmp_path / "t")}), [sequence("a", 1)], [sequence("c", 3)])
