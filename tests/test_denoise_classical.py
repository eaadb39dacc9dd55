"""Classical baselines: they must do what each is for, measured on synthetic images with a known answer."""
import numpy as np
import pytest

from denoise.classical import msrcr, remove_dots
from denoise.registry import make_denoiser
from denoise.synthetic import dotted_example


def gain_invariant_rmse(out, clean):
    a = np.stack([out.ravel().astype(float), np.ones(out.size)], axis=1)
    coef, *_ = np.linalg.lstsq(a, clean.ravel().astype(float), rcond=None)
    return float(np.sqrt(np.mean((a @ coef - clean.ravel()) ** 2)))


@pytest.mark.parametrize("regime, gain", [("bright", 0.9), ("low-light", 0.6), ("dark", 0.6)])
def test_ir_classical_removes_dots_in_every_lighting(regime, gain):
    # at the D455's own 640×480, where the dots have their real size relative to the scene
    ir, clean = dotted_example(480, 640, regime, seed=5)
    out = make_denoiser("ir-classical")(ir)
    assert gain_invariant_rmse(out, clean) < gain * gain_invariant_rmse(ir, clean)


def test_ir_classical_fills_the_dark_between_dots():
    ir, _ = dotted_example(96, 128, "dark", seed=6)
    assert np.percentile(ir, 25) < 15  # the raw frame is mostly black between dots
    out = remove_dots(ir)
    assert np.percentile(out, 25) > 2 * np.percentile(ir, 25) + 10


def test_clahe_raises_local_contrast():
    rng = np.random.default_rng(0)
    flat = (100 + 8 * rng.random((64, 64))).astype(np.uint8)
    rgb = np.repeat(flat[..., None], 3, axis=2)
    out = make_denoiser("clahe")(rgb)
    assert out.std() > 3 * flat.std()


def test_retinex_removes_smooth_illumination():
    # a checkerboard under a strong left-to-right illumination ramp: Retinex keeps the checks and flattens the ramp
    # (its largest surround, σ = 250 px, deliberately keeps some of the global tone)
    yy, xx = np.mgrid[0:96, 0:128]
    reflectance = np.where(((yy // 8) + (xx // 8)) % 2 == 0, 0.3, 0.7)
    illumination = 0.1 + 0.9 * xx / 127
    grey = np.round(255 * reflectance * illumination).astype(np.uint8)
    out = make_denoiser("retinex")(np.repeat(grey[..., None], 3, axis=2)).astype(float)

    def ramp(img):  # mean brightness of the right quarter over the left quarter
        return img[:, 96:].mean() / max(img[:, :32].mean(), 1)

    assert ramp(grey) > 4 and ramp(out) < 0.6 * ramp(grey)
    bright = reflectance > 0.5
    assert out[bright].mean() > out[~bright].mean() + 40


def test_msrcr_colour_restoration_weights_channels_by_chromaticity():
    rgb = np.zeros((32, 32, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 180, 90, 30
    rgb[:, 16:] //= 3  # a shadow: the lit half is brighter than its surround
    out = msrcr(rgb)
    assert out.shape == rgb.shape and out.min() >= 0 and out.max() <= 1
    lit = out[:, 4:12]
    assert np.all(lit[..., 0] > lit[..., 1]) and np.all(lit[..., 1] > lit[..., 2])
    grey_world = msrcr(rgb[..., 0])  # one channel: plain multi-scale Retinex
    assert grey_world.ndim == 2 and grey_world[:, 4:12].mean() > grey_world[:, 20:28].mean()
