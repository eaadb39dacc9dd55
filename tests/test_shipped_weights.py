"""What ships is what was trained: every weights/vocabulary file matches the sha256 recorded beside it and loads offline."""
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from datasets.errors import InputError
from denoise.registry import make_denoiser
from denoise.weights import MODELS, WEIGHTS_DIR, default_weights_path, load_weights

ROOT = Path(__file__).resolve().parents[1]


def test_every_learned_denoiser_ships_weights():
    assert {p.stem for p in WEIGHTS_DIR.glob("*.pt")} == set(MODELS)
    assert {p.stem for p in WEIGHTS_DIR.glob("*.json")} == set(MODELS)


@pytest.mark.parametrize("name", list(MODELS))
def test_shipped_denoiser_matches_its_record_and_runs(name, tmp_path):
    path = default_weights_path(name)
    record = json.loads(path.with_suffix(".json").read_text())
    assert hashlib.sha256(path.read_bytes()).hexdigest() == record["sha256"]
    assert record["model"] == name and record["weights"] == path.name
    assert '"/' not in path.with_suffix(".json").read_text()  # no absolute paths of the machine that made it
    assert record["seed"] == 0 and "slam train-denoiser" in record["command"]
    assert not set(record["train_sequences"]) & set(record["val_sequences"])
    assert not any(s.startswith("test-") for s in record["train_sequences"] + record["val_sequences"])
    out = make_denoiser(name)(np.zeros((48, 64), np.uint8))
    assert out.shape == (48, 64) and out.dtype == np.uint8
    corrupt = tmp_path / f"{name}.pt"
    corrupt.write_bytes(path.read_bytes()[: 1000])
    with pytest.raises(InputError, match=str(corrupt)):
        make_denoiser(name, weights=corrupt)


@pytest.mark.parametrize("features, binary", [("orb", True), ("superpoint", False)])
def test_shipped_vocabulary_matches_its_checksum(features, binary):
    from slam.vocabulary import Vocabulary

    path = ROOT / "slam" / "vocabularies" / f"{features}.npz"
    voc = Vocabulary.load(path)  # verifies the .npz.sha256 beside it
    assert voc.k == 1000 and voc.binary == binary
    record = json.loads(path.with_suffix(".json").read_text())
    assert record["seed"] == 0 and record["features"] == features
    assert not any(name.startswith("test-") for name in record["inputs"])


def test_shipped_zero_dce_brightens_a_dark_frame_without_blowing_it_out():
    rng = np.random.default_rng(0)
    scene = np.full((64, 96, 3), 40.0)
    scene[24:40, 40:56] = 10.0  # a dark object on a dim wall
    dark = np.clip(scene + rng.normal(0, 2, scene.shape), 0, 255).astype(np.uint8)
    out = make_denoiser("zero-dce")(dark).astype(float)
    assert out.mean() > 2.5 * dark.mean()  # an untrained DCE-Net leaves the level about where it was
    assert (out >= 250).mean() < 0.01
    assert out[24:40, 40:56].mean() < out[:16].mean()  # the object stays darker than the wall


def corner_scores(extractor, seed: int = 3, images: int = 12) -> tuple[float, float]:
    """(recall, precision) of an extractor's keypoints against the true corners of rendered shapes, within 3 px."""
    from frontend.metrics import detection_precision_recall
    from frontend.synthetic_shapes import render_synthetic

    rng = np.random.default_rng(seed)
    found = corners = hits = keypoints = 0.0
    for shape in ("polygon", "star", "checkerboard", "cube") * (images // 4):
        sample = render_synthetic(rng, 240, 320, shape)
        kp = extractor.extract(sample.image).keypoints
        if not len(kp) or not len(sample.corners):
            continue
        precision, recall = detection_precision_recall(kp, sample.corners, 3.0)  # pooled below over all images
        found, corners = found + recall * len(sample.corners), corners + len(sample.corners)
        hits, keypoints = hits + precision * len(kp), keypoints + len(kp)
    return found / max(corners, 1), hits / max(keypoints, 1)


@pytest.mark.slow
def test_shipped_superpoint_matches_its_record_and_finds_corners():
    from frontend.registry import make_extractor
    from frontend.superpoint import SHIPPED_WEIGHTS

    record = json.loads(SHIPPED_WEIGHTS.with_name(SHIPPED_WEIGHTS.name + ".json").read_text())
    assert hashlib.sha256(SHIPPED_WEIGHTS.read_bytes()).hexdigest() == record["sha256"]
    assert record["stage"] == "joint" and record["seed"] == 0 and record["layout"] == "superpoint_v1"
    assert "slam train-features" in record["command"] and record["init"]["sha256"]
    recordings = record["arguments"]["recordings"]
    assert recordings and not any("test-" in Path(r).name for r in recordings)
    trained = corner_scores(make_extractor("superpoint", top_k=100))
    untrained = corner_scores(make_extractor("superpoint", "random", top_k=100))
    # trained the SuperPoint way it fires on corners (0.93 / 0.87 measured); an untrained network does not (0.03 / 0.003)
    assert trained[0] > 0.8 and trained[1] > 0.6 and untrained[1] < 0.1


@pytest.mark.parametrize("name", ["llformer", "cidnet"])
def test_shipped_paired_colour_baselines_brighten_a_dim_frame_and_keep_its_structure(name):
    rng = np.random.default_rng(0)
    scene = np.full((64, 96, 3), 60.0)
    scene[24:40, 40:56] = 15.0  # a dark object on a dim wall, as a low-light frame after auto-exposure
    dim = np.clip(scene + rng.normal(0, 6, scene.shape), 0, 255).astype(np.uint8)
    out = make_denoiser(name)(dim).astype(float)
    assert out[:16].mean() > 1.3 * dim[:16].mean()  # lit like the lit twins it learnt from
    assert out[24:40, 40:56].mean() < out[:16].mean() - 20  # the object stays darker than the wall
    assert out[:16].std() < dim[:16].std()  # and the sensor noise is smoothed


def test_clear_ir_fusion_is_a_network_on_ir_fusions_image_and_clear_ir_the_papers():
    paper = load_weights(default_weights_path("clear-ir"), "clear-ir")
    assert not paper.config.prior and not paper.config.fused_input and paper.config.input_frames == 1
    assert load_weights(default_weights_path("clear-ir-fusion"), "clear-ir-fusion").config.fused_input
    with pytest.raises(InputError, match="not a network on ir-fusion's image"):
        load_weights(default_weights_path("clear-ir"), "clear-ir-fusion")


def test_clear_ir_fusion_keeps_the_dark_scene_where_the_paper_network_goes_flat():
    """On the bundled ELL sample, with its depth: the output's contrast, not flat grey (issue 23)."""
    from datasets.bag_reader import open_recording
    from denoise.fusion_prior import resized_view

    bag = ROOT / "data" / "sample" / "test-office_sq1_ell" / "seq.bag"
    fusion, paper = make_denoiser("clear-ir-fusion"), make_denoiser("clear-ir")
    with open_recording(bag) as rec:
        camera = rec.rig.ir1.scaled(0.5)
        for i, frame in enumerate(rec.frames()):
            ir, depth = resized_view(frame.ir, frame.depth.astype(np.float32) * rec.rig.depth_scale, 0.5)
            ours, flat = fusion.denoise_view(ir, depth, camera), paper(ir)
            if i == 12:
                break
    assert ours.std() > 2.5 * flat.std()
    assert 40 < ours.mean() < 215  # not blown out or black either
