"""SuperPoint: architecture and weights layout, loader errors, heatmap → keypoints, descriptors, extractor contract."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from datasets.errors import InputError
from frontend import make_extractor
from frontend.keypoints import cell_heatmap, detect_peaks, nms_mask, refine_subpixel, sample_descriptors
from frontend.superpoint import SuperPointExtractor, SuperPointNet, expected_state_shapes, load_superpoint_state

torch.set_num_threads(1)

# superpoint_v1.pth (MagicLeap) parameter names and shapes, written out so a renamed layer fails this test
PUBLISHED = {
    "conv1a": (64, 1, 3, 3), "conv1b": (64, 64, 3, 3), "conv2a": (64, 64, 3, 3), "conv2b": (64, 64, 3, 3),
    "conv3a": (128, 64, 3, 3), "conv3b": (128, 128, 3, 3), "conv4a": (128, 128, 3, 3), "conv4b": (128, 128, 3, 3),
    "convPa": (256, 128, 3, 3), "convPb": (65, 256, 1, 1), "convDa": (256, 128, 3, 3), "convDb": (256, 256, 1, 1),
}


def random_published_state(seed=0):
    g = torch.Generator().manual_seed(seed)
    state = {}
    for name, shape in PUBLISHED.items():
        state[f"{name}.weight"] = torch.randn(shape, generator=g) * 0.05
        state[f"{name}.bias"] = torch.randn(shape[0], generator=g) * 0.01
    return state


def test_network_has_the_published_layout_and_output_shapes():
    expected = {f"{n}.weight": s for n, s in PUBLISHED.items()} | {f"{n}.bias": (s[0],) for n, s in PUBLISHED.items()}
    assert expected_state_shapes() == expected
    logits, desc = SuperPointNet()(torch.rand(2, 1, 48, 64))
    assert logits.shape == (2, 65, 6, 8) and desc.shape == (2, 256, 6, 8)


def test_loader_reads_a_published_layout_state_dict_and_uses_it(tmp_path):
    state = random_published_state()
    path = tmp_path / "superpoint_v1.pth"
    torch.save(state, path)
    loaded = load_superpoint_state(path)
    assert all(torch.equal(loaded[k], state[k]) for k in state)
    image = (np.random.default_rng(0).random((64, 80)) * 255).astype(np.uint8)
    a = SuperPointExtractor(path, top_k=50).extract(image)
    b = SuperPointExtractor(random_published_state(), top_k=50).extract(image)  # same weights, as a dict
    c = SuperPointExtractor(random_published_state(seed=1), top_k=50).extract(image)
    np.testing.assert_array_equal(a.keypoints, b.keypoints)
    assert not np.array_equal(a.descriptors[:5], c.descriptors[:5])


def test_loader_rejects_missing_corrupt_and_wrong_shaped_files(tmp_path, monkeypatch):
    with pytest.raises(InputError, match="nothere.pth.*not found"):
        load_superpoint_state(tmp_path / "nothere.pth")
    corrupt = tmp_path / "corrupt.pth"
    corrupt.write_bytes(b"this is not a torch file")
    with pytest.raises(InputError, match="corrupt.pth"):
        load_superpoint_state(corrupt)
    truncated = tmp_path / "truncated.pth"
    torch.save(random_published_state(), truncated)
    truncated.write_bytes(truncated.read_bytes()[:5000])
    with pytest.raises(InputError, match="truncated.pth"):
        load_superpoint_state(truncated)
    wrong = random_published_state()
    wrong["convDb.weight"] = torch.zeros(128, 256, 1, 1)
    torch.save(wrong, tmp_path / "wrong.pth")
    with pytest.raises(InputError, match=r"wrong.pth.*convDb.weight.*\(128, 256, 1, 1\).*\(256, 256, 1, 1\)"):
        load_superpoint_state(tmp_path / "wrong.pth")
    missing = random_published_state()
    del missing["convPb.bias"]
    torch.save(missing, tmp_path / "missing.pth")
    with pytest.raises(InputError, match="missing.pth.*missing convPb.bias"):
        load_superpoint_state(tmp_path / "missing.pth")
    monkeypatch.setattr("frontend.superpoint.SHIPPED_WEIGHTS", tmp_path / "gone" / "superpoint_joint.pth")
    with pytest.raises(InputError, match="gone/superpoint_joint.pth: SuperPoint weights file not found"):
        make_extractor("superpoint")  # the shipped file, when a broken install lacks it


def test_depth_to_space_puts_each_channel_at_its_pixel_of_the_cell():
    logits = torch.full((1, 65, 2, 3), -20.0)
    logits[0, 8 * 5 + 2, 1, 2] = 20.0  # cell (row 1, col 2), in-cell row 5, col 2
    heat = cell_heatmap(logits)
    assert heat.shape == (1, 1, 16, 24)
    assert tuple((heat[0, 0] == heat.max()).nonzero()[0].tolist()) == (8 + 5, 16 + 2)


def blob_heatmap(centres, h=60, w=80, sigma=1.2):
    yy, xx = np.mgrid[:h, :w].astype(np.float32)
    heat = np.zeros((h, w), np.float32)
    for (x, y), amp in centres:
        heat = np.maximum(heat, amp * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma ** 2)))
    return torch.from_numpy(heat)[None, None]


def test_peaks_are_found_at_sub_pixel_positions_with_nms_threshold_border_and_top_k():
    truth = [((20.3, 15.7), 0.9), ((50.6, 30.2), 0.8), ((52.9, 31.0), 0.5), ((70.4, 40.5), 0.05), ((1.2, 30.0), 0.9)]
    heat = blob_heatmap(truth)
    (xy, scores), = detect_peaks(heat, nms_radius=4, threshold=0.1, border=4, top_k=10)
    # (52.9, 31) is suppressed by its stronger neighbour, (70.4, 40.5) is under threshold, (1.2, 30) on the border
    expected = np.array([[20.3, 15.7], [50.6, 30.2]])
    assert xy.shape == (2, 2) and np.all(np.diff(scores.numpy()) <= 0)
    assert np.abs(xy.numpy() - expected).max() < 0.15  # integer peaks would be off by up to 0.5
    (xy1, _), = detect_peaks(heat, nms_radius=4, threshold=0.1, border=4, top_k=1)
    assert np.abs(xy1.numpy() - [[20.3, 15.7]]).max() < 0.15
    (xy0, _), = detect_peaks(heat, nms_radius=1, threshold=0.1, border=0, top_k=0)
    assert len(xy0) == 4  # weaker radius lets the neighbour through, no border keeps the edge blob


def test_nms_is_a_max_pool_and_subpixel_stays_in_its_pixel():
    heat = torch.zeros(1, 1, 9, 9)
    heat[0, 0, 4, 4], heat[0, 0, 4, 6], heat[0, 0, 1, 1] = 1.0, 0.9, 0.5
    keep = nms_mask(heat, 2) & (heat > 0)
    assert keep[0, 0].nonzero().tolist() == [[1, 1], [4, 4]]
    ramp = torch.arange(9.0).repeat(9, 1)  # monotone: the parabola vertex is far outside
    xy = refine_subpixel(ramp, torch.tensor([[4, 4]]))
    assert abs(float(xy[0, 0]) - 4) <= 0.5


def test_descriptor_sampling_interpolates_between_cell_centres():
    dmap = torch.zeros(2, 2, 2)
    dmap[0, :, 0], dmap[1, :, 1] = 1.0, 1.0  # left column points along e0, right along e1
    at_centres = sample_descriptors(dmap, torch.tensor([[3.5, 3.5], [11.5, 3.5]]), cell=8)
    np.testing.assert_allclose(at_centres.numpy(), [[1, 0], [0, 1]], atol=1e-6)
    midway = sample_descriptors(dmap, torch.tensor([[7.5, 3.5]]), cell=8)
    np.testing.assert_allclose(midway.numpy(), [[2 ** -0.5, 2 ** -0.5]], atol=1e-6)


def test_extractor_contract_on_odd_sizes_and_batches():
    rng = np.random.default_rng(1)
    extractor = make_extractor("superpoint", weights="random", top_k=100, border=6)
    images = [(rng.random((61, 83)) * 255).astype(np.uint8) for _ in range(3)] + [np.zeros((40, 48), np.uint8) + 7]
    batch = extractor.extract_batch(images)
    single = extractor.extract(images[1])
    np.testing.assert_allclose(batch[1].keypoints, single.keypoints, atol=1e-4)
    for f, im in zip(batch, images):
        h, w = im.shape
        assert f.image_size == (w, h) and not f.binary and f.dim == 256
        assert f.keypoints.dtype == np.float32 and f.descriptors.dtype == np.float32
        assert len(f) <= 100 and np.all(np.diff(f.scores) <= 0)
        if len(f):
            assert np.allclose(np.linalg.norm(f.descriptors, axis=1), 1, atol=1e-5)
            assert f.keypoints[:, 0].min() >= 5.5 and f.keypoints[:, 0].max() <= w - 1 - 5.5
            assert f.keypoints[:, 1].min() >= 5.5 and f.keypoints[:, 1].max() <= h - 1 - 5.5
    assert len(batch[0]) > 0
    with pytest.raises(ValueError, match="grey H×W uint8"):
        extractor.extract(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(InputError, match="unknown option"):
        make_extractor("superpoint", weights="random", topk=5)
    with pytest.raises(InputError, match="unknown extractor"):
        make_extractor("sift")


def test_descriptors_follow_content_under_a_shift():
    """Network and sampling are shift-equivariant: content moved by whole cells gives the same descriptor there."""
    base = F.avg_pool2d(torch.rand(1, 1, 160, 192, generator=torch.Generator().manual_seed(2)), 3, 1, 1)
    a_img, b_img = base[..., 0:128, 0:160], base[..., 8:136, 16:176]  # b(p − (16, 8)) = a(p)
    net = SuperPointNet()
    net.load_state_dict({k: v * 0 if k.endswith("bias") else v for k, v in random_published_state(3).items()})
    pts = torch.tensor([[80.0, 64.0], [75.3, 60.6]])  # far enough inside that the 84-px receptive field sees no edge
    with torch.no_grad():
        da, db = net(a_img)[1][0], net(b_img)[1][0]
    a = sample_descriptors(da, pts, 8)
    b = sample_descriptors(db, pts - torch.tensor([16.0, 8.0]), 8)
    assert torch.allclose(a, b, atol=1e-4)
    assert not torch.allclose(a, sample_descriptors(db, pts, 8), atol=1e-2)
