"""The simulator's NIR training targets: rendered beside the bag, lined up with the training pairs frame by frame,
and the tone mix keeps the NIR structure at the clean target's brightness."""
import numpy as np
import pytest

import slam.cli
from datasets.errors import InputError
from datasets.sim.truth import TruthReader
from denoise.sim_targets import nir_tone, truth_reader
from denoise.train_command import _sequence
from denoise.train_data import load_sources
from datasets.training_inputs import resolve_input


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "office-1_sq1_ell"
    assert slam.cli.main(["sim", "--scene", "office-1", "--seq", "sq1", "--light", "ell", "--color-light", "well-lit",
                          "--max-frames", "3", "--decimate", "10", "--out", str(out)]) == 0
    return out


def test_the_nir_target_is_the_scene_without_dots_and_differs_from_the_grey_one(rendered):
    truth = TruthReader(rendered / "truth")
    assert truth.has_nir
    frame = truth[1]
    nir = frame.clean_nir.astype(np.float32)
    assert nir.shape == frame.clean.shape
    # the same geometry: edges in the same places, but its own albedos (not a copy of the grey target)
    assert 0.5 < np.corrcoef(nir.ravel(), frame.clean.ravel())[0, 1] < 0.99
    # no dots: the image is no brighter at the dot pixels than around them
    assert abs(nir[frame.dot_mask].mean() - nir[~frame.dot_mask].mean()) < 10


def test_pairs_take_the_nir_target_of_their_own_frame(rendered):
    sequence = _sequence(resolve_input(rendered))
    colour = load_sources(sequence, paired=True)
    nir = load_sources(_sequence(resolve_input(rendered)), paired=True, sim_target="nir")
    truth = TruthReader(rendered / "truth")
    assert len(nir) == len(colour) == 3
    for i, (c, n) in enumerate(zip(colour, nir)):
        assert np.array_equal(c.input, n.input)
        assert np.array_equal(n.target, truth.nir(i)) and n.mask.all()
        # the frame's own NIR image lines up with its warped colour target better than the next frame's does
        own = np.corrcoef(n.target[c.mask], c.target[c.mask])[0, 1]
        other = np.corrcoef(truth.nir((i + 1) % 3)[c.mask], c.target[c.mask])[0, 1]
        assert own > other + 0.05


def test_the_tone_mix_keeps_nir_structure_at_the_clean_brightness():
    rng = np.random.default_rng(0)
    nir = np.clip(150 + 60 * np.sign(np.sin(np.arange(640) / 3.0))[None].repeat(480, 0)
                  + rng.normal(0, 2, (480, 640)), 0, 255).astype(np.uint8)
    clean = np.full((480, 640), 80, np.uint8)
    mixed = nir_tone(nir, clean).astype(np.float32)
    assert abs(mixed[40:-40, 40:-40].mean() - 80) < 3
    assert np.corrcoef(mixed.ravel(), nir.ravel())[0, 1] > 0.99


def test_a_recording_without_nir_targets_is_named(tmp_path, rendered):
    with pytest.raises(InputError, match="seq.bag: --sim-target nir needs a simulator output"):
        truth_reader(None, "seq.bag", "nir")
    (tmp_path / "truth").mkdir()
    (tmp_path / "truth" / "markers.jsonl").write_text("")
    with pytest.raises(InputError, match="no NIR targets"):
        truth_reader(tmp_path / "truth", "x", "nir")


def test_the_flag_refuses_what_it_cannot_combine_with(tmp_path, rendered):
    code = slam.cli.main(["train-denoiser", str(rendered), "--val", str(rendered), "--model", "clear-ir",
                          "--sim-target", "nir", "--temporal-weight", "1", "--out", str(tmp_path / "run")])
    assert code != 0
