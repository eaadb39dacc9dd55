"""Exposure normalisation: one gain per whole frame, the same in training crops and at inference."""
import numpy as np
import torch

from denoise.base import TorchDenoiser
from denoise.exposure import MAX_GAIN, exposure_gain
from denoise.train_data import CropDataset, CropSource
from denoise.weights import build_model

torch.set_num_threads(1)


def test_gain_brings_the_mean_to_the_target_and_is_bounded():
    rng = np.random.default_rng(0)
    dark = rng.integers(0, 30, (48, 64)).astype(np.uint8)
    g = exposure_gain(dark, 0.35)
    assert abs(dark.mean() / 255.0 * g - 0.35) < 1e-6
    assert exposure_gain(dark, None) == 1.0
    assert exposure_gain(np.zeros((8, 8), np.uint8), 0.35) == MAX_GAIN  # black stays black, no division by zero
    bright = np.full((8, 8), 200, np.uint8)
    assert exposure_gain(bright, 0.35) < 1.0  # over-exposed frames are brought down too


def test_denoiser_output_does_not_depend_on_the_exposure_of_its_input():
    model = torch.nn.Identity()  # shows exactly what the network is fed
    rng = np.random.default_rng(1)
    frame = rng.integers(0, 20, (32, 40)).astype(np.uint8) * 4  # dark, multiples of 4 so /4 is exact
    darker = frame // 4
    norm = TorchDenoiser("unet", model, exposure_mean=0.35)
    plain = TorchDenoiser("unet", model)
    assert np.abs(norm(frame).astype(int) - norm(darker).astype(int)).max() <= 1
    assert np.abs(plain(frame).astype(int) - plain(darker).astype(int)).max() > 1  # without it the input level shows


def test_training_crops_carry_the_gain_of_their_whole_frame():
    frame = np.zeros((64, 64), np.uint8)
    frame[:, :32] = 40  # a crop of the right half is black: its own mean would give another gain
    g = exposure_gain(frame, 0.35)
    source = CropSource(frame, np.full_like(frame, 100), np.ones(frame.shape, bool), g)
    item = CropDataset([source], 64, 0, None)[0]
    assert torch.allclose(item["input"].max(), torch.tensor(min(1.0, 40 / 255 * g)), atol=1e-3)
    assert torch.allclose(item["target"].max(), torch.tensor(100 / 255), atol=1e-3)  # the target is not scaled


def test_weights_files_without_the_setting_run_without_normalisation():
    assert build_model("clear-ir", {"widths": [32, 64, 128]}).config.exposure_mean is None
    assert build_model("unet", {"exposure_mean": 0.35}).config.exposure_mean == 0.35
