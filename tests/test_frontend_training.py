"""Training: the detector learns labelled corners, losses mean what they say, runs resume exactly, CLI records."""
import argparse
import json

import cv2
import numpy as np
import pytest
import torch

from datasets.errors import InputError
from frontend import train_command
from frontend.metrics import detection_precision_recall
from frontend.superpoint import SuperPointExtractor, load_superpoint_state, random_superpoint
from frontend.synthetic_shapes import corner_labels, render_synthetic
from frontend.train import (TrainConfig, to_batch, adapted_heatmap, descriptor_loss, detector_loss,
                            file_sha256, pseudo_label, train)

torch.set_num_threads(1)


@pytest.mark.slow
def test_a_short_training_teaches_the_detector_where_the_labelled_corners_are():
    """End to end: labels → 65-way loss → heatmap decoding → NMS → keypoints land on the shapes' corners.

    Fitting four images is a matter of a hundred-odd steps; the loop stops once the loss is low, so the check of
    where the keypoints land does not depend on how fast one CPU's rounding lets Adam get there.
    """
    rng = np.random.default_rng(0)
    samples = [render_synthetic(rng, 64, 64, s) for s in ("polygon", "checkerboard", "cube", "star")]
    images = to_batch([s.image for s in samples])
    labels = torch.from_numpy(np.stack([corner_labels(s.corners, 64, 64) for s in samples]))
    net = random_superpoint(0)

    def top_corner_precision():  # the N strongest keypoints against the N true corners
        return np.mean([detection_precision_recall(
            SuperPointExtractor(net, detection_threshold=0.0, nms_radius=2, border=0, top_k=len(s.corners))
            .extract(s.image).keypoints, s.corners, 2.0)[0] for s in samples])

    assert top_corner_precision() < 0.3
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    for step in range(300):
        net.train()
        loss = detector_loss(net(images)[0], labels)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        optimizer.step()
        if loss.item() < 0.05:
            break
    assert loss.item() < 0.05
    assert top_corner_precision() > 0.75


def test_detector_loss_is_cross_entropy_over_valid_cells():
    logits = torch.zeros(1, 65, 1, 2)
    logits[0, 64, 0, 0] = 10.0  # confident "no corner" in cell 0
    labels = torch.tensor([[[64, 5]]])
    per_cell = [float(torch.nn.functional.cross_entropy(logits[..., i], labels[..., i])) for i in range(2)]
    assert float(detector_loss(logits, labels)) == pytest.approx(np.mean(per_cell), rel=1e-5)
    only_first = torch.tensor([[[True, False]]])
    assert float(detector_loss(logits, labels, only_first)) == pytest.approx(per_cell[0], rel=1e-5)


def test_descriptor_loss_rewards_descriptors_that_follow_the_homography():
    config = TrainConfig.tiny("joint")
    g = torch.Generator().manual_seed(0)
    desc0 = torch.randn(1, 16, 4, 5, generator=g)
    shift = torch.tensor([[[1.0, 0, 8], [0, 1, 0], [0, 0, 1]]], dtype=torch.float64)  # one cell to the right
    follows = torch.roll(desc0, 1, dims=3)  # cell j of image 1 shows cell j − 1 of image 0
    valid = torch.ones(1, 1, 32, 40)
    good = float(descriptor_loss(desc0, follows, shift, valid, config))
    wrong = float(descriptor_loss(desc0, desc0, shift, valid, config))  # ignores the motion
    assert good < 0.5 * wrong
    # identical descriptors where they correspond: only negatives above the margin cost anything
    unit = torch.nn.functional.normalize(follows, dim=1).flatten(2)[0]
    row, col = torch.arange(20) // 5, torch.arange(20) % 5  # cell (row, col) of image 0 lands on (row, col + 1)
    positives = ((row[:, None] == row[None]) & (col[:, None] + 1 == col[None])).float()
    dots = torch.nn.functional.normalize(desc0, dim=1).flatten(2)[0].t() @ unit
    negatives = (1 - positives) * torch.relu(dots - config.negative_margin)
    positive_cost = config.positive_weight * positives * torch.relu(config.positive_margin - dots)
    assert good == pytest.approx(float((negatives + positive_cost).mean()), rel=1e-4)


def test_homographic_adaptation_warps_heatmaps_back_onto_the_image():
    """With an identity 'detector' the aggregate must reproduce the image, not a smeared or shifted copy."""
    rng = np.random.default_rng(1)
    image = cv2.GaussianBlur((rng.random((48, 64)) * 255).astype(np.uint8), (0, 0), 3)
    image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX)
    aggregate = adapted_heatmap(lambda x: x, image, rng, num_homographies=8, erode=0)
    reference = image.astype(np.float32) / 255
    assert np.abs(aggregate - reference)[4:-4, 4:-4].mean() < 0.02
    flipped = adapted_heatmap(lambda x: x.flip(-1), image, rng, num_homographies=0)
    assert np.abs(flipped - reference).mean() > 0.05


def write_frames(folder, n=2, size=(72, 96)):
    folder.mkdir()
    rng = np.random.default_rng(3)
    for i in range(n):
        s = render_synthetic(rng, *size, "checkerboard")
        cv2.imwrite(str(folder / f"frame_{i:03d}.png"), s.image)
    return folder


def test_training_resumes_to_exactly_the_uninterrupted_result(tmp_path):
    config = TrainConfig.tiny("shapes", steps=4, checkpoint_every=2)
    whole = train(config, tmp_path / "whole", progress=False, command="slam train-features --tiny")
    train(TrainConfig.tiny("shapes", steps=2, checkpoint_every=2), tmp_path / "split", progress=False)
    resumed = train(config, tmp_path / "split", resume=True, progress=False)
    a, b = load_superpoint_state(whole.weights), load_superpoint_state(resumed.weights)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert resumed.final_loss == pytest.approx(whole.final_loss)
    start = random_superpoint(0).state_dict()
    assert not torch.equal(a["conv1a.weight"], start["conv1a.weight"])  # it did train

    record = json.loads(whole.metadata.read_text())
    assert record["sha256"] == file_sha256(whole.weights) and record["command"] == "slam train-features --tiny"
    assert record["stage"] == "shapes" and record["steps"] == 4 and record["seed"] == 0
    with pytest.raises(InputError, match="different configuration.*lr"):
        train(TrainConfig.tiny("shapes", steps=6, lr=0.5), tmp_path / "split", resume=True, progress=False)


def test_joint_stage_trains_on_pseudo_labelled_frames(tmp_path):
    rng = np.random.default_rng(4)
    frames = [render_synthetic(rng, 72, 96, "cube").image for _ in range(2)]
    labelled = list(pseudo_label(random_superpoint(1), frames, num_homographies=2, threshold=0.0, top_k=20,
                                 progress=False))
    assert [len(s.keypoints) for s in labelled] == [20, 20]
    result = train(TrainConfig.tiny("joint"), tmp_path, labelled=labelled, progress=False)
    assert np.isfinite(result.final_loss)
    assert SuperPointExtractor(result.weights, top_k=10).extract(frames[0]).dim == 256
    with pytest.raises(InputError, match="smaller than"):
        train(TrainConfig.tiny("joint", height=128, width=128), tmp_path, labelled=labelled, progress=False)


def cli_args(*argv):
    parser = argparse.ArgumentParser()
    train_command.configure(parser)
    return parser.parse_args(list(argv))


def test_train_features_command_runs_both_stages_and_reports_bad_input(tmp_path, capsys):
    out = tmp_path / "out"
    assert train_command.run(cli_args("--tiny", "--out", str(out), "--no-progress")) == 0
    shapes = out / "superpoint_shapes.pth"
    assert shapes.is_file() and json.loads((out / "superpoint_shapes.pth.json").read_text())["arguments"]["tiny"]
    frames = write_frames(tmp_path / "frames")
    argv = ("--tiny", "--stage", "joint", "--out", str(out), "--images", str(frames), "--init", str(shapes),
            "--homographies", "2", "--no-progress")
    assert train_command.run(cli_args(*argv)) == 0
    record = json.loads((out / "superpoint_joint.pth.json").read_text())
    assert record["init"]["sha256"] == file_sha256(shapes) and record["pseudo_labels"]["frames"] == 2
    cached = (out / "pseudo_labels.npz").stat().st_mtime_ns
    assert train_command.run(cli_args(*argv)) == 0
    assert (out / "pseudo_labels.npz").stat().st_mtime_ns == cached  # same frames and detector: labels reused
    assert "weights:" in capsys.readouterr().out

    with pytest.raises(InputError, match="--images"):
        train_command.run(cli_args("--tiny", "--stage", "joint", "--out", str(out), "--init", str(shapes)))
    with pytest.raises(InputError, match="nowhere"):
        train_command.run(cli_args("--tiny", "--stage", "joint", "--out", str(out), "--init", str(shapes),
                                   "--images", str(tmp_path / "nowhere")))
    (frames / "broken.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="broken.png"):
        train_command.run(cli_args(*argv))
    with pytest.raises(InputError, match="--device"):
        train_command.run(cli_args("--tiny", "--out", str(out), "--device", "tpu:x"))
    with pytest.raises(InputError, match="multiple of 8"):
        train_command.run(cli_args("--out", str(out), "--height", "50", "--steps", "1"))


@pytest.mark.slow
def test_joint_stage_takes_training_recordings_in_every_view_and_refuses_test_scenes(tmp_path, capsys):
    import slam.cli
    from frontend.training_frames import recording_frames

    sim = tmp_path / "office-3"
    assert slam.cli.main(["sim", "--scene", "office-3", "--seq", "fb", "--light", "ll", "--max-frames", "2",
                          "--decimate", "15", "--no-color", "--out", str(sim)]) == 0
    names, images = recording_frames([sim], every=1, scale=0.5, progress=False)
    assert names == [f"office-3/{i:06d}/{v}" for i in (0, 1) for v in ("raw-ir", "clear-ir", "clean")]
    assert all(im.shape == (240, 320) and im.dtype == np.uint8 for im in images)
    raw, denoised, clean = images[:3]
    # three different pictures of one frame: the denoised one is closer to the clean target than raw IR is
    assert np.abs(denoised.astype(int) - clean).mean() < np.abs(raw.astype(int) - clean).mean()
    out = tmp_path / "out"
    assert train_command.run(cli_args("--tiny", "--out", str(out), "--no-progress")) == 0
    argv = ["--tiny", "--stage", "joint", "--out", str(out), "--init", str(out / "superpoint_shapes.pth"),
            "--homographies", "1", "--no-progress", "--recordings", str(sim), "--views", "raw-ir", "--every", "1"]
    assert train_command.run(cli_args(*argv)) == 0
    assert json.loads((out / "superpoint_joint.pth.json").read_text())["pseudo_labels"]["frames"] == 2

    test_scene = tmp_path / "test-lab"
    test_scene.mkdir()
    (test_scene / "meta.json").write_text(json.dumps({"scene": "test-lab", "bag": "seq.bag"}))
    with pytest.raises(InputError, match="reserved for testing"):
        recording_frames([test_scene], progress=False)
    with pytest.raises(InputError, match="one of --recordings or --images"):
        train_command.run(cli_args(*argv, "--images", str(tmp_path)))
