"""`slam sim` end to end: the files it promises, determinism, bad flags, and the bag reads back with its truth."""
import hashlib
import json

import numpy as np
import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.sim.truth import TruthReader
from datasets.trajectory import read_tum


def sim(out, *extra):
    return slam.cli.main(["sim", "--scene", "test-office", "--seq", "sq1", "--light", "ell", "--max-frames", "2",
                          "--decimate", "15", "--out", str(out), *extra])


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    assert sim(out / "a") == 0
    return out / "a"


def test_outputs_and_round_trip(rendered):
    for name in ("seq.bag", "groundtruth.tum", "preview.png", "meta.json", "truth/markers.jsonl"):
        assert (rendered / name).is_file(), name
    meta = json.loads((rendered / "meta.json").read_text())
    assert meta["frames"] == 2 and meta["fps"] == 2.0 and not meta["interrupted"]
    gt = read_tum(rendered / "groundtruth.tum")
    truth = TruthReader(rendered / "truth")
    with open_recording(rendered / "seq.bag") as rec:
        frames = list(rec.frames())
        assert rec.layout.name == "realsense-ros"
        assert rec.ground_truth is not None and np.allclose(rec.ground_truth.poses, gt.poses, atol=1e-6)
    assert len(frames) == 2 and np.allclose([f.t for f in frames], gt.t)
    for f in frames:
        assert f.ir.shape == (480, 640) and f.depth.dtype == np.uint16 and f.color.shape == (480, 640, 3)
        assert f.emitter_on is True
        t = truth[f.index]
        assert t.clean.shape == f.ir.shape and t.dot_mask.any()
        # the dots are what separates the emitter-on frame from the emitter-off one
        assert f.ir[t.dot_mask].mean() > t.ir_emitter_off[t.dot_mask].mean() + 20


def test_same_seed_same_bytes_other_seed_other_bytes(rendered, tmp_path):
    assert sim(tmp_path / "b") == 0
    assert digest(rendered / "seq.bag") == digest(tmp_path / "b" / "seq.bag")
    assert sim(tmp_path / "c", "--seed", "1") == 0
    assert digest(rendered / "seq.bag") != digest(tmp_path / "c" / "seq.bag")


def test_alternating_emitter_is_seen_by_info(tmp_path, capsys):
    out = tmp_path / "alt"
    assert slam.cli.main(["sim", "--scene", "office-2", "--seq", "fb", "--light", "ll", "--max-frames", "4",
                          "--decimate", "10", "--emitter", "alternating", "--layout", "librealsense",
                          "--out", str(out)]) == 0
    capsys.readouterr()
    assert slam.cli.main(["info", str(out / "seq.bag")]) == 0
    text = capsys.readouterr().out
    assert "librealsense" in text and "alternating" in text


@pytest.mark.parametrize("flags, message", [
    (["--decimate", "0"], "--decimate"),
    (["--height", "1.5"], "--height"),
    (["--laser-power", "500"], "laser power"),
    (["--laps", "0"], "--laps"),
    (["--seq", "fb", "--laps", "3"], "--laps"),
])
def test_bad_flags_exit_2_with_one_line(tmp_path, capsys, flags, message):
    assert sim(tmp_path / "bad", *flags) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_paired_colour_capture_is_lit_while_ir_stays_dark(rendered, tmp_path):
    out = tmp_path / "paired"
    assert sim(out, "--color-light", "well-lit") == 0
    with open_recording(out / "seq.bag") as rec:
        paired = list(rec.frames())
    with open_recording(rendered / "seq.bag") as rec:
        dark = list(rec.frames())
    for p, d in zip(paired, dark):
        assert np.array_equal(p.ir, d.ir)  # the IR pass is the same dark capture
        # lit colour has real image structure; dark colour is mostly noise around a low mean
        assert p.color.std() > 2 * d.color.std() or p.color.mean() > 2 * d.color.mean()
    assert json.loads((out / "meta.json").read_text())["color_light"] == "well-lit"


def test_laps_render_the_laps_drive(tmp_path):
    from datasets.sim.command import T0
    from datasets.sim.laps import laps_trajectory
    from datasets.sim.scenes import make_scene

    assert sim(tmp_path / "laps", "--laps", "3", "--seed", "2") == 0
    meta = json.loads((tmp_path / "laps" / "meta.json").read_text())
    gt = read_tum(tmp_path / "laps" / "groundtruth.tum")
    area = make_scene("test-office").drive_area
    want = laps_trajectory(area.centre, area.half_side, 3, seed=2, t0=T0)
    assert meta["laps"] == 3 and len(gt) == 2
    assert np.allclose(gt.poses, want.poses[::15][:2], atol=1e-6)
