"""`slam denoise`: bags round-trip with a denoised IR1 topic beside the raw one (every other stream unchanged), images
and image folders at any size, and one-line errors for bad input."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.layouts import LIBREALSENSE, REALSENSE_ROS
from denoise.registry import make_denoiser
from denoise.weights import build_model, save_weights


@pytest.fixture
def slam(monkeypatch, capsys):
    """slam(*argv) -> (exit code, stdout, stderr) through the real CLI, with the command registered."""
    from slam import cli

    monkeypatch.setitem(cli.COMMANDS, "denoise", ("denoise.denoise_command", "denoise frames"))

    def call(*argv):
        rc = cli.main(["denoise", *map(str, argv)])
        out = capsys.readouterr()
        return rc, out.out, out.err
    return call


@pytest.fixture
def unet_weights(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "unet.pt"
    save_weights(path, "unet", build_model("unet"))
    return path


def _write_bag(path, rig, frames, layout, fmt):
    with BagWriter(path, rig, layout=layout, fmt=fmt, streams=["ir", "depth", "color"]) as w:
        for f in frames:
            w.write(f)
            T = np.eye(4)
            T[:3, 3] = (f.index * 0.1, 0.0, 0.0)
            w.write_ground_truth(f.t, T)


@pytest.mark.parametrize("layout, fmt, name", [(REALSENSE_ROS, "ros1", "in.bag"), (LIBREALSENSE, "ros2", "in")])
def test_bag_round_trip_adds_the_denoised_topic_and_keeps_every_stream(tmp_path, slam, bag_rig, bag_make_frames,
                                                                      layout, fmt, name):
    frames = bag_make_frames(bag_rig, 4)
    for f in frames:
        f.ir2 = None
    source = tmp_path / name
    _write_bag(source, bag_rig, frames, layout, fmt)
    out = tmp_path / ("out.bag" if fmt == "ros1" else "out")
    rc, stdout, _ = slam(source, "--model", "ir-classical", "--out", out)
    assert rc == 0 and "4 frames" in stdout
    topic = ("/camera/infra1/image_denoised" if layout == REALSENSE_ROS
             else "/device_0/sensor_0/Infrared_1/image_denoised/data")
    with open_recording(out) as rec:
        assert rec.layout.name == layout and rec.fmt == fmt
        assert topic in rec.topics and rec.topics[topic].count == 4
        copied = list(rec.frames())
        assert rec.ground_truth is not None and np.allclose(rec.ground_truth.poses[:, 0, 3], [0, 0.1, 0.2, 0.3])
        assert rec.rig.ir1 == bag_rig.ir1 and np.allclose(rec.rig.T_ir1_color, bag_rig.T_ir1_color)
    assert len(copied) == 4
    for a, b in zip(copied, frames):
        assert np.array_equal(a.ir, b.ir) and np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)
        assert a.emitter_on == b.emitter_on and a.t == pytest.approx(b.t)
    with open_recording(out, ir_topic=topic) as rec:
        denoised = [f.ir for f in rec.frames()]
    remover = make_denoiser("ir-classical")
    assert all(np.array_equal(d, remover(f.ir)) for d, f in zip(denoised, frames))


def test_librealsense_output_still_plays_back_in_librealsense(tmp_path, slam, bag_rig, bag_make_frames,
                                                              rs_paced_pipeline, rs_complete_playback):
    frames = bag_make_frames(bag_rig, 3, emitter=lambda i: True)
    _write_bag(tmp_path / "in.bag", bag_rig, frames, LIBREALSENSE, "ros1")
    assert slam(tmp_path / "in.bag", "--model", "raw", "--out", tmp_path / "out.bag")[0] == 0

    def play():
        pipeline = rs_paced_pipeline(tmp_path / "out.bag")
        played = []
        try:
            while True:
                ok, frameset = pipeline.try_wait_for_frames(10000 if len(played) < 3 else 300)  # generous: shared CPUs
                if not ok:
                    break
                played.append(np.asanyarray(frameset.get_infrared_frame(1).get_data()).copy())
        finally:
            pipeline.stop()
        return played

    played = rs_complete_playback(play, 3)
    assert len(played) == 3 and all(np.array_equal(p, f.ir) for p, f in zip(played, frames))


def test_image_folder_keeps_names_and_sizes(tmp_path, slam, unet_weights):
    rng = np.random.default_rng(0)
    src = tmp_path / "frames"
    src.mkdir()
    images = {"a.png": rng.integers(0, 256, (37, 53), dtype=np.uint8),  # not a multiple of 8: padded and cropped
              "b.jpg": rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
              "c.png": rng.integers(0, 256, (30, 41), dtype=np.uint16)}  # a raw16 dump of 0–255 values
    for name, image in images.items():
        cv2.imwrite(str(src / name), image)
    (src / "notes.txt").write_text("not an image")
    out = tmp_path / "denoised"
    rc, stdout, _ = slam(src, "--model", "unet", "--weights", unet_weights, "--out", out)
    assert rc == 0 and "3 images" in stdout
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.jpg", "c.png"]
    denoiser = make_denoiser("unet", unet_weights)
    for name in ("a.png", "c.png"):
        got = cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED)
        assert got.shape == images[name].shape and got.dtype == np.uint8
        assert np.array_equal(got, denoiser(cv2.imread(str(src / name), cv2.IMREAD_UNCHANGED).astype(np.uint8)))
    assert cv2.imread(str(out / "b.jpg"), cv2.IMREAD_UNCHANGED).shape == (48, 64)


def test_single_image_to_a_file_or_into_a_folder(tmp_path, slam):
    image = np.random.default_rng(1).integers(0, 256, (20, 30), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "in.png"), image)
    assert slam(tmp_path / "in.png", "--model", "ir-classical", "--out", tmp_path / "x.png")[0] == 0
    assert slam(tmp_path / "in.png", "--model", "ir-classical", "--out", tmp_path / "into")[0] == 0
    expected = make_denoiser("ir-classical")(image)
    assert np.array_equal(cv2.imread(str(tmp_path / "x.png"), 0), expected)
    assert np.array_equal(cv2.imread(str(tmp_path / "into" / "in.png"), 0), expected)


@pytest.mark.parametrize("case, message", [
    ("missing input", "no such file or folder"),
    ("unknown model", "unknown denoiser 'nope'"),
    ("missing weights", "weights file not found"),
    ("unreadable image", "not a readable PNG/JPEG image"),
    ("output inside input", "must not be inside the input"),
    ("overwrite input", "would overwrite the input"),
    ("colour model on a bag", "enhances the colour stream"),
    ("not a bag", "not a bag"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, slam, bag_rig, bag_make_frames, case, message):
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "ok.png"), np.zeros((8, 8), np.uint8))
    (tmp_path / "broken.png").write_bytes(b"\x89PNG but not really")
    (tmp_path / "notes.dat").write_text("hello")
    if case == "colour model on a bag":
        _write_bag(tmp_path / "in.bag", bag_rig, bag_make_frames(bag_rig, 2), REALSENSE_ROS, "ros1")
    argv = {
        "missing input": [tmp_path / "nothing.bag", "--out", tmp_path / "o.bag"],
        "unknown model": [folder, "--model", "nope", "--out", tmp_path / "o"],
        "missing weights": [folder, "--model", "clear-ir", "--weights", tmp_path / "none.pt", "--out", tmp_path / "o"],
        "unreadable image": [tmp_path / "broken.png", "--model", "raw", "--out", tmp_path / "o.png"],
        "output inside input": [folder, "--model", "raw", "--out", folder / "sub"],
        "overwrite input": [folder / "ok.png", "--model", "raw", "--out", folder],
        "colour model on a bag": [tmp_path / "in.bag", "--model", "clahe", "--out", tmp_path / "o.bag"],
        "not a bag": [tmp_path / "notes.dat", "--model", "raw", "--out", tmp_path / "o.bag"],
    }[case]
    rc, _, err = slam(*argv)
    assert rc == 2
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.bag").exists() and not (folder / "sub").exists()


def test_onnxruntime_is_the_default_path_and_matches_eager_torch(unet_weights):
    pytest.importorskip("onnxruntime")
    from denoise.onnx_runtime import OnnxModel

    fast, eager = make_denoiser("unet", unet_weights), make_denoiser("unet", unet_weights, backend="torch")
    assert isinstance(fast.model, OnnxModel) and not isinstance(eager.model, OnnxModel)
    image = np.random.default_rng(4).integers(0, 256, (45, 61), dtype=np.uint8)  # padded to 48×64 and cropped
    assert np.abs(fast(image).astype(int) - eager(image).astype(int)).max() <= 1


def test_without_onnxruntime_the_fallback_says_so_in_one_line(unet_weights, monkeypatch, caplog):
    import denoise.onnx_runtime as onnx_runtime
    from datasets.errors import InputError

    monkeypatch.setattr(onnx_runtime, "onnxruntime_available", lambda: False)
    with caplog.at_level("WARNING", logger="denoise.onnx_runtime"):
        denoiser = make_denoiser("unet", unet_weights)
    assert not isinstance(denoiser.model, onnx_runtime.OnnxModel)
    assert [r.getMessage().count("\n") for r in caplog.records] == [0]
    assert "onnxruntime is not installed: unet runs in eager torch" in caplog.text
    with pytest.raises(InputError, match="onnxruntime is not installed"):
        make_denoiser("unet", unet_weights, backend="onnxruntime")
