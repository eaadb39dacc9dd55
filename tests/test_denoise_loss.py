"""The masked denoising loss and the perceptual feature extractors."""
import pytest
import torch
from torch.nn import functional as F

from datasets.errors import InputError
from denoise.loss import DenoiseLoss, DenoiseLossConfig, ssim, ssim_map
from denoise.perceptual import VGG19_LAYOUT, VGG19Features, make_feature_extractor

torch.set_num_threads(1)


def smooth_image(seed, shape=(2, 1, 40, 40)):
    g = torch.Generator().manual_seed(seed)
    return F.avg_pool2d(torch.rand(shape, generator=g), 5, 1, 2)


def half_mask(shape=(2, 1, 40, 40)):
    m = torch.zeros(shape)
    m[..., :, :20] = 1
    return m


def test_loss_is_zero_for_a_perfect_prediction_and_grows_with_error():
    loss = DenoiseLoss()
    target = smooth_image(0)
    mask = torch.ones_like(target)
    perfect = loss.terms(target, target, mask)
    assert all(float(v) == pytest.approx(0.0, abs=1e-5) for k, v in perfect.items() if k != "tv")
    assert float(loss(target, target, mask)) == pytest.approx(loss.config.tv * float(perfect["tv"]), abs=1e-5)
    g = torch.Generator().manual_seed(1)
    small = (target + 0.02 * torch.randn(target.shape, generator=g)).clamp(0, 1)
    large = (target + 0.2 * torch.randn(target.shape, generator=g)).clamp(0, 1)
    terms_small, terms_large = loss.terms(small, target, mask), loss.terms(large, target, mask)
    for name in ("mae", "ssim", "laplacian", "sobel", "perceptual"):
        assert terms_small[name] < terms_large[name], name


def test_every_term_ignores_pixels_without_a_target():
    loss = DenoiseLoss()
    target, mask = smooth_image(0), half_mask()
    pred = smooth_image(1)
    garbage = pred.clone()
    garbage[..., :, 24:] = torch.rand_like(garbage[..., :, 24:])  # beyond every stencil's reach of the valid half
    target_garbage = target.clone()
    target_garbage[..., :, 20:] = 1.0 - target_garbage[..., :, 20:]
    a = loss.terms(pred, target, mask)
    b = loss.terms(garbage, target_garbage, mask)
    for name in a:
        if name == "perceptual":  # a receptive field crosses the mask border: invalid pixels are pasted from target
            continue
        assert torch.allclose(a[name], b[name], atol=1e-6), name
    # the perceptual term sees the prediction only where the mask is set
    c = loss.terms(pred, target, mask)["perceptual"]
    d = loss.terms(torch.where(mask > 0, pred, torch.rand_like(pred)), target, mask)["perceptual"]
    assert torch.allclose(c, d, atol=1e-6)
    # and an empty mask gives a finite, zero loss rather than NaN
    assert float(loss(pred, target, torch.zeros_like(mask))) == 0.0


def test_ssim_matches_the_textbook_formula_on_a_constant_shift():
    # y = x + c: contrast and structure terms are 1, so SSIM is the luminance term of the local means.
    x = smooth_image(3, (1, 1, 33, 33))
    y = x + 0.1
    w = torch.exp(-(torch.arange(11.0) - 5) ** 2 / (2 * 1.5 ** 2))
    w = (w[:, None] * w[None, :]) / w.sum() ** 2
    mx = (x[0, 0, 11:22, 11:22] * w).sum()
    my = mx + 0.1
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    vx = (x[0, 0, 11:22, 11:22] ** 2 * w).sum() - mx ** 2
    expected = (2 * mx * my + c1) * (2 * vx + c2) / ((mx ** 2 + my ** 2 + c1) * (2 * vx + c2))
    s, _ = ssim_map(x, y)
    assert float(s[0, 0, 16, 16]) == pytest.approx(float(expected), rel=1e-4)
    assert float(ssim(x, x)) == pytest.approx(1.0, abs=1e-5)


def test_config_weights_favour_ssim_and_perceptual():
    c = DenoiseLossConfig()
    others = (c.mae, c.laplacian, c.sobel, c.tv)
    assert min(c.ssim, c.perceptual) > max(others)
    only_mae = DenoiseLoss(DenoiseLossConfig(mae=1, ssim=0, laplacian=0, sobel=0, perceptual=0, tv=0))
    target, pred = smooth_image(0), smooth_image(1)
    mask = torch.ones_like(target)
    assert only_mae.extractor is None
    assert torch.allclose(only_mae(pred, target, mask), (pred - target).abs().mean())


def torchvision_like_vgg19_state(seed=0):
    """A random state dict with torchvision vgg19's keys and shapes (features and classifier)."""
    g = torch.Generator().manual_seed(seed)
    state, index, channels = {}, 0, 3
    for item in VGG19_LAYOUT:
        if item == "M":
            index += 1
            continue
        state[f"features.{index}.weight"] = torch.randn(item, channels, 3, 3, generator=g) * 0.05
        state[f"features.{index}.bias"] = torch.randn(item, generator=g) * 0.01
        channels = item
        index += 2
    for i, (o, n) in {0: (4096, 25088), 3: (4096, 4096), 6: (1000, 4096)}.items():
        state[f"classifier.{i}.weight"] = torch.zeros(1, 1).expand(o, n)  # right shape, no memory
        state[f"classifier.{i}.bias"] = torch.zeros(o)
    return state


def test_vgg19_loads_a_torchvision_state_dict(tmp_path):
    state = torchvision_like_vgg19_state()
    assert len([k for k in state if k.startswith("features.")]) == 32 and "features.34.weight" in state
    path = tmp_path / "vgg19.pth"
    torch.save(state, path)
    assert path.stat().st_size < 100e6  # the expanded classifier tensors keep their one-element storage
    vgg = make_feature_extractor("vgg19", path)
    assert torch.equal(vgg.features[34].weight, state["features.34.weight"])
    assert torch.equal(vgg.features[0].bias, state["features.0.bias"])
    feats = vgg(torch.rand(1, 1, 32, 32))
    assert [f.shape[1:] for f in feats] == [(64, 32, 32), (128, 16, 16), (256, 8, 8)]
    assert not any(p.requires_grad for p in vgg.parameters())


def test_vgg19_loader_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match="nothere.pth"):
        make_feature_extractor("vgg19", tmp_path / "nothere.pth")
    state = torchvision_like_vgg19_state()
    state["features.10.weight"] = state["features.10.weight"][:, :64]  # wrong shape
    bad = tmp_path / "bad.pth"
    torch.save({k: v for k, v in state.items() if k.startswith("features.")}, bad)
    with pytest.raises(InputError, match="bad.pth"):
        make_feature_extractor("vgg19", bad)
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="junk.pth"):
        make_feature_extractor("vgg19", junk)
    with pytest.raises(InputError, match="needs --perceptual-weights"):
        make_feature_extractor("vgg19")
    with pytest.raises(InputError, match="unknown feature extractor"):
        make_feature_extractor("alexnet")


def test_random_vgg_features_are_fixed_across_instances():
    a, b = VGG19Features().randomise(), VGG19Features().randomise()
    assert torch.equal(a.features[5].weight, b.features[5].weight)
    assert not torch.equal(VGG19Features().randomise(1).features[5].weight, a.features[5].weight)
