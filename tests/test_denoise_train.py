"""Denoiser training: augmentation, the split, reproducibility, resume, early stopping, outputs, torchrun, command."""
import argparse
import hashlib
import json
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from datasets.errors import InputError
from datasets import training_inputs
from denoise import train_command
from denoise.augment import AugmentConfig
from denoise.loss import DenoiseLoss, DenoiseLossConfig, parse_loss_weights
from denoise.registry import make_denoiser
from denoise.synthetic import synthetic_sequence
from denoise.train import TrainConfig, train
from denoise.train_data import CropDataset, CropSource, Sequence, load_sources, split_by_sequence

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]


def sequence(name, seed, frames=2):
    rig, fs = synthetic_sequence(frames, 48, 64, seed)
    return Sequence(name, rig, lambda: fs)


def tiny_config(out, **kw):
    base = dict(model="clear-ir", out_dir=str(out), epochs=2, batch_size=2, crop=32, crops_per_frame=2)
    base.update(kw)
    return TrainConfig(**base)


def run_training(out, seed=0, **kw):
    return train(tiny_config(out, seed=seed, **kw), [sequence("a", 1), sequence("b", 2)], [sequence("c", 3)],
                 command="test")


def test_augmentation_moves_input_target_and_mask_together():
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 256, (60, 80), dtype=np.uint8), (0, 0), 2)
    mask = np.ones((60, 80), bool)
    mask[:, :10] = False
    data = CropDataset([CropSource(image, image.copy(), mask)], 40, seed=3, augment=AugmentConfig(),
                       crops_per_frame=8)
    seen_invalid = False
    for i in range(len(data)):
        item = data[i]
        m = item["mask"][0] > 0
        assert torch.allclose(item["input"][0][m], item["target"][0][m], atol=1e-6)
        seen_invalid |= bool((~m).any())
    assert seen_invalid  # rotations reach outside the frame or into the masked strip, and those pixels drop out
    first = data[0]["input"]
    data.set_epoch(1)
    assert not torch.equal(first, data[0]["input"])  # a new epoch, new augmentations
    data.set_epoch(0)
    assert torch.equal(first, data[0]["input"])  # and the same ones again for the same epoch
    val = CropDataset([CropSource(image, image, mask)], 40, seed=3, augment=None)
    v0 = val[0]["input"]
    val.set_epoch(5)
    assert torch.equal(v0, val[0]["input"])  # validation crops are fixed


def test_image_scale_resizes_input_target_and_mask_as_slam_run_resizes_frames():
    seq = sequence("a", 1)
    full, half = load_sources(seq, True, exposure_mean=0.35), load_sources(seq, True, exposure_mean=0.35,
                                                                           image_scale=0.5)
    assert len(full) == len(half) > 0
    for f, h in zip(full, half):
        assert h.input.shape == h.target.shape == h.mask.shape == (24, 32)
        assert np.array_equal(h.input, cv2.resize(f.input, (32, 24), interpolation=cv2.INTER_AREA))
        # a half-size pixel keeps its target only where all four it averages had one
        whole = f.mask.reshape(24, 2, 32, 2).all(axis=(1, 3))
        assert np.array_equal(h.mask, whole) and h.gain == pytest.approx(f.gain, rel=0.05)


def test_split_is_by_whole_sequence_and_seeded():
    names = [f"seq{i:02d}" for i in range(20)]
    train_names, val_names = split_by_sequence(names, 0.1, seed=0)
    assert len(val_names) == 2 and not set(train_names) & set(val_names)
    assert sorted(train_names + val_names) == names
    assert split_by_sequence(names, 0.1, seed=0) == (train_names, val_names)
    assert split_by_sequence(names, 0.1, seed=1) != (train_names, val_names)
    assert split_by_sequence(["a", "b"], 0.1, 0)[1] in (["a"], ["b"])
    with pytest.raises(InputError, match="at least 2"):
        split_by_sequence(["only"], 0.1, 0)
    with pytest.raises(InputError, match="both the training and the validation"):
        train(tiny_config("unused"), [sequence("a", 1)], [sequence("a", 1)])


@pytest.mark.parametrize("option, value, message", [("crop", 30, "--crop 30"), ("epochs", 0, "--epochs 0"),
                                                     ("batch_size", 0, "--batch-size 0"), ("every", 0, "--every 0"),
                                                     ("image_scale", 0.0, "--image-scale 0.0")])
def test_bad_options_are_input_errors(tmp_path, option, value, message):
    with pytest.raises(InputError, match=message):
        train(tiny_config(tmp_path, **{option: value}), [sequence("a", 1)], [sequence("b", 2)])
    assert not (tmp_path / "checkpoint.pt").exists()


@pytest.mark.slow
def test_same_seed_same_weights_and_the_record_beside_them(tmp_path):
    a = run_training(tmp_path / "a", seed=7)
    b = run_training(tmp_path / "b", seed=7)
    c = run_training(tmp_path / "c", seed=8)
    assert a.sha256 == b.sha256 != c.sha256
    assert hashlib.sha256(a.weights.read_bytes()).hexdigest() == a.sha256
    record = json.loads((tmp_path / "a" / "clear-ir.json").read_text())
    assert record["sha256"] == a.sha256 and record["seed"] == 7 and record["command"] == "test"
    assert record["train_sequences"] == ["a", "b"] and record["val_sequences"] == ["c"]
    assert '"/' not in json.dumps(record)  # provenance without the machine's absolute paths
    assert Path(record["config"]["out_dir"]).resolve() == (tmp_path / "a").resolve()
    log = (tmp_path / "a" / "log.csv").read_text().splitlines()
    assert log[0] == "epoch,train_loss,val_loss,lr,best" and len(log) == 3
    curve = cv2.imread(str(tmp_path / "a" / "loss_curve.png"))
    assert curve is not None and curve.shape[2] == 3 and (curve < 250).any()
    denoiser = make_denoiser("clear-ir", a.weights)
    assert denoiser(np.zeros((30, 50), np.uint8)).shape == (30, 50)


def test_resume_continues_exactly(tmp_path, monkeypatch):
    whole = run_training(tmp_path / "whole", epochs=3)

    import denoise.train as train_module
    real_write_log = train_module._write_log
    calls = []

    def crash_after_first_epoch(*args):
        real_write_log(*args)
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt  # the checkpoint of epoch 1 is on disk

    monkeypatch.setattr(train_module, "_write_log", crash_after_first_epoch)
    with pytest.raises(KeyboardInterrupt):
        run_training(tmp_path / "split", epochs=3)
    monkeypatch.setattr(train_module, "_write_log", real_write_log)
    with pytest.raises(InputError, match="--resume"):
        run_training(tmp_path / "split", epochs=3)
    resumed = run_training(tmp_path / "split", epochs=3, resume=True)
    assert resumed.epochs_run == 3 and resumed.sha256 == whole.sha256
    with pytest.raises(InputError, match="no checkpoint"):
        run_training(tmp_path / "fresh", resume=True)


def test_fine_tuning_starts_from_the_given_weights(tmp_path):
    from denoise.weights import load_weights

    base = run_training(tmp_path / "base", seed=3)
    # lr 0: the fine-tuned weights are the starting weights, so they must be base's, not a fresh initialisation
    tuned = run_training(tmp_path / "tuned", seed=4, lr=0.0, min_lr=0.0, init_weights=str(base.weights))
    fresh = run_training(tmp_path / "fresh", seed=4, lr=0.0, min_lr=0.0)
    a, b, c = (load_weights(r.weights, "clear-ir").state_dict() for r in (base, tuned, fresh))
    assert all(torch.equal(a[k], b[k]) for k in a) and not all(torch.equal(a[k], c[k]) for k in a)
    with pytest.raises(InputError, match="missing.pt"):
        run_training(tmp_path / "bad", init_weights=str(tmp_path / "missing.pt"))


def test_early_stopping_on_a_flat_validation_loss(tmp_path):
    result = run_training(tmp_path, epochs=6, patience=2, lr=0.0, min_lr=0.0)
    assert result.epochs_run == 3 and result.best_epoch == 1


def test_zero_dce_trains_on_colour_frames(tmp_path):
    result = run_training(tmp_path, model="zero-dce", epochs=1)
    denoiser = make_denoiser("zero-dce", result.weights)
    assert denoiser(np.full((20, 30, 3), 40, np.uint8)).shape == (20, 30)


class FakeRecording:
    """datasets.bag_reader's Recording as far as training uses it."""

    opened: list = []

    def __init__(self, path):
        FakeRecording.opened.append(Path(path))
        self.rig, self._frames = synthetic_sequence(2, 48, 64, seed=sum(map(ord, str(path))))
        self.closed = False

    def frames(self):
        return iter(self._frames)

    def close(self):
        self.closed = True


def command_args(inputs, out, *extra):
    parser = argparse.ArgumentParser()
    train_command.configure(parser)
    return parser.parse_args([*map(str, inputs), "--out", str(out), "--epochs", "1", "--crop", "32",
                              "--batch-size", "2", "--crops-per-frame", "2", *extra])


@pytest.fixture
def fake_reader(monkeypatch):
    monkeypatch.setitem(sys.modules, "datasets.bag_reader", types.SimpleNamespace(open_recording=FakeRecording))


def test_train_denoiser_command(tmp_path, fake_reader):
    bags = [tmp_path / f"{n}.bag" for n in ("north", "south", "east")]
    for b in bags:
        b.write_bytes(b"")
    assert train_command.run(command_args(bags, tmp_path / "out", "--model", "unet")) == 0
    record = json.loads((tmp_path / "out" / "unet.json").read_text())
    assert sorted(record["train_sequences"] + record["val_sequences"]) == ["east", "north", "south"]
    assert len(record["val_sequences"]) == 1
    assert record["command"].startswith("slam train-denoiser ") and "--model unet" in record["command"]
    assert make_denoiser("unet", tmp_path / "out" / "unet.pt").exposure_mean == 0.35
    assert train_command.run(command_args(bags, tmp_path / "off", "--model", "unet", "--exposure-mean", "off")) == 0
    record = json.loads((tmp_path / "off" / "unet.json").read_text())
    assert "--exposure-mean off" in record["command"]  # the recorded command reproduces the run
    assert make_denoiser("unet", tmp_path / "off" / "unet.pt").exposure_mean is None
    with pytest.raises(InputError, match="missing.bag"):
        train_command.run(command_args([tmp_path / "missing.bag", bags[0]], tmp_path / "out2"))
    with pytest.raises(InputError, match="vgg.pth"):
        train_command.run(command_args(bags, tmp_path / "out3", "--perceptual", "vgg19",
                                       "--perceptual-weights", str(tmp_path / "vgg.pth")))


def simulator_output(folder, scene):
    folder.mkdir()
    (folder / "seq.bag").write_bytes(b"")
    (folder / "meta.json").write_text(json.dumps({"scene": scene, "bag": "seq.bag"}))
    return folder


def test_simulator_folders_are_sequences_named_after_the_folder(tmp_path, fake_reader):
    FakeRecording.opened.clear()
    folders = [simulator_output(tmp_path / f"sim_{i}", "office-1") for i in range(3)]
    assert train_command.run(command_args(folders, tmp_path / "out", "--model", "unet")) == 0
    assert FakeRecording.opened == [f / "seq.bag" for f in folders]
    record = json.loads((tmp_path / "out" / "unet.json").read_text())
    assert sorted(record["train_sequences"] + record["val_sequences"]) == ["sim_0", "sim_1", "sim_2"]
    inside = training_inputs.resolve_input(folders[0] / "seq.bag")  # the bag itself, named by its folder
    assert inside.name == "sim_0" and inside.meta["scene"] == "office-1"


def test_reserved_scenes_are_refused(tmp_path, fake_reader, monkeypatch):
    train_folder = simulator_output(tmp_path / "sim_a", "office-1")
    test_folder = simulator_output(tmp_path / "sim_b", "test-office")
    with pytest.raises(InputError, match="reserved"):  # datasets.sim.scenes decides, whatever it is now
        train_command.run(command_args([train_folder, test_folder], tmp_path / "out"))
    with pytest.raises(InputError, match="reserved"):  # also when the bag inside is named
        train_command.run(command_args([train_folder, test_folder / "seq.bag"], tmp_path / "out"))
    assert not (tmp_path / "out").exists()  # refused before anything was read or written

    unknown = simulator_output(tmp_path / "sim_c", "office-99")
    with pytest.raises(InputError, match="unknown scene 'office-99'"):
        training_inputs.check_training_scene(training_inputs.resolve_input(unknown))
    training_inputs.check_training_scene(training_inputs.resolve_input(train_folder))  # a training scene passes
    (train_folder / "meta.json").write_text("{not json")
    with pytest.raises(InputError, match="meta.json"):
        training_inputs.resolve_input(train_folder)


TORCHRUN_SCRIPT = textwrap.dedent("""
    import sys, torch
    torch.set_num_threads(1)
    from denoise.synthetic import synthetic_sequence
    from denoise.train import TrainConfig, train
    from denoise.train_data import Sequence

    def sequence(name, seed):
        rig, frames = synthetic_sequence(2, 48, 64, seed)
        return Sequence(name, rig, lambda: frames)

    config = TrainConfig(model="unet", out_dir=sys.argv[1], epochs=2, batch_size=2, crop=32, crops_per_frame=2)
    train(config, [sequence("a", 1), sequence("b", 2)], [sequence("c", 3)], command="torchrun test")
""")


@pytest.mark.slow
def test_two_process_distributed_training(tmp_path):
    script = tmp_path / "ddp_train.py"
    script.write_text(TORCHRUN_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                           str(script), str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads((tmp_path / "out" / "unet.json").read_text())
    assert record["world_size"] == 2 and record["epochs_run"] == 2
    checkpoint = torch.load(tmp_path / "out" / "checkpoint.pt", weights_only=True)
    assert len(checkpoint["rng"]) == 2  # both ranks' RNG states were gathered
    assert not torch.equal(checkpoint["rng"][0]["cpu"], checkpoint["rng"][1]["cpu"])  # dropout seeded per rank
    assert make_denoiser("unet", tmp_path / "out" / "unet.pt").name == "unet"


def test_training_in_chunks_equals_one_run(tmp_path):
    """--stop-after ends an invocation early with weights and record; resuming finishes the same schedule exactly."""
    whole = run_training(tmp_path / "whole", epochs=3)
    first = run_training(tmp_path / "chunks", epochs=3, stop_after=1)
    assert first.epochs_run == 1 and (tmp_path / "chunks" / "clear-ir.json").is_file()
    rest = run_training(tmp_path / "chunks", epochs=3, resume=True)
    assert rest.epochs_run == 3 and rest.sha256 == whole.sha256


def test_a_time_budget_ends_the_invocation_before_an_epoch_that_would_overrun_it(tmp_path):
    """--stop-after-minutes: the first epoch always runs, the next only where the slowest epoch so far still fits."""
    short = run_training(tmp_path / "short", epochs=3, stop_after_minutes=1e-4)  # 6 ms: no second epoch fits
    assert short.epochs_run == 1 and (tmp_path / "short" / "clear-ir.json").is_file()
    rest = run_training(tmp_path / "short", epochs=3, resume=True, stop_after_minutes=60.0)
    assert rest.epochs_run == 3 and rest.sha256 == run_training(tmp_path / "whole", epochs=3).sha256
    with pytest.raises(InputError, match="--stop-after-minutes 0"):
        run_training(tmp_path / "bad", stop_after_minutes=0.0)


def test_exposure_mean_flag_takes_a_mean_in_0_1_or_off():
    assert train_command._exposure("off") is None and train_command._exposure("0.35") == 0.35
    for bad in ("0", "1.5", "bright"):
        with pytest.raises(argparse.ArgumentTypeError, match="'off'"):
            train_command._exposure(bad)


def test_loss_weights_flag_sets_the_terms_and_is_recorded(tmp_path, fake_reader):
    bags = [tmp_path / f"{n}.bag" for n in ("north", "south", "east")]
    for b in bags:
        b.write_bytes(b"")
    args = command_args(bags, tmp_path / "out", "--loss-weights", "mae=0,tv=0.5")
    config = train_command.training_config(args)
    assert (config.loss.mae, config.loss.tv) == (0.0, 0.5)
    assert config.loss.ssim == DenoiseLossConfig().ssim  # terms not named keep their defaults
    assert train_command.run(args) == 0
    record = json.loads((tmp_path / "out" / "clear-ir.json").read_text())
    assert "--loss-weights mae=0,tv=0.5" in record["command"]
    assert record["config"]["loss"]["mae"] == 0.0 and record["config"]["loss"]["tv"] == 0.5


@pytest.mark.parametrize("text, message", [("mse=1", "mse"), ("ssim=-0.1", ">= 0"), ("ssim=abc", "not a number"),
                                           ("ssim", "TERM=WEIGHT"), ("tv=nan", "finite"), ("mae=1,mae=2", "twice"),
                                           (",", "TERM=WEIGHT")])
def test_bad_loss_weights_are_input_errors_naming_the_flag(tmp_path, fake_reader, text, message):
    bag = tmp_path / "a.bag"
    bag.write_bytes(b"")
    FakeRecording.opened.clear()
    with pytest.raises(InputError, match="--loss-weights") as error:
        train_command.run(command_args([bag, bag], tmp_path / "out", "--loss-weights", text))
    assert message in str(error.value)
    assert FakeRecording.opened == [] and not (tmp_path / "out").exists()  # refused before any work


def test_zeroed_loss_weight_removes_exactly_that_term():
    g = torch.Generator().manual_seed(0)
    target, pred = torch.rand(1, 1, 32, 32, generator=g), torch.rand(1, 1, 32, 32, generator=g)
    mask = torch.ones_like(target)
    weights = parse_loss_weights("mae=1,ssim=2,laplacian=3,sobel=4,perceptual=0,tv=5")
    full = DenoiseLoss(DenoiseLossConfig(**weights))
    terms = full.terms(pred, target, mask)
    assert "perceptual" not in terms and full.extractor is None
    without_sobel = DenoiseLoss(DenoiseLossConfig(**{**weights, "sobel": 0.0}))
    assert float(full(pred, target, mask) - without_sobel(pred, target, mask)) == pytest.approx(
        4 * float(terms["sobel"]), rel=1e-5)
