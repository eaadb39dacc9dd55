"""bench/denoise_loss_ablation.py: every variant is the train command with exactly the intended loss change."""
import argparse
from pathlib import Path

import pytest

from bench import denoise_loss_ablation as ablation
from denoise import train_command
from denoise.loss import LOSS_TERMS, DenoiseLossConfig


def variant_config(variant, resume=False):
    args = ablation.parse_args(["--runs", "/tmp/runs-x"])
    parser = argparse.ArgumentParser()
    train_command.configure(parser)
    targs = parser.parse_args(ablation.train_argv(args, variant, resume))
    return args, targs, train_command.training_config(targs)


def test_each_zero_variant_drops_exactly_one_term():
    default = DenoiseLossConfig()
    for term in LOSS_TERMS:
        _, _, config = variant_config(f"no-{term}")
        for other in LOSS_TERMS:
            assert getattr(config.loss, other) == (0.0 if other == term else getattr(default, other))


def test_every_variant_shares_data_seed_and_budget_and_differs_only_in_the_loss():
    seen = set()
    for variant in ablation.VARIANTS:
        args, targs, config = variant_config(variant)
        assert config.out_dir == str(Path("/tmp/runs-x") / variant)
        assert (config.seed, config.epochs, config.crop, config.every, config.batch_size) == (
            args.seed, args.epochs, args.crop, args.every, args.batch_size)
        assert config.patience >= config.epochs  # no early stop: every variant takes the same steps
        assert [Path(p).name for p in targs.inputs] == list(ablation.TRAIN_SEQUENCES)
        assert [Path(p).name for p in targs.val] == list(ablation.VAL_SEQUENCES)
        seen.add((config.loss.mae, config.loss.ssim, config.loss.laplacian, config.loss.sobel, config.loss.perceptual,
                  config.loss.tv, config.loss.perceptual_extractor))
    assert len(seen) == len(ablation.VARIANTS)  # no two variants train the same loss
    _, _, equal = variant_config("equal")
    assert len({getattr(equal.loss, t) for t in LOSS_TERMS}) == 1
    assert variant_config("perceptual-xfeat")[2].loss.perceptual_extractor == "xfeat"
    assert variant_config("default", resume=True)[2].resume


def test_split_is_whole_sequences_and_never_a_reserved_scene():
    from datasets.sim.scenes import TEST_SCENES

    assert not set(ablation.TRAIN_SEQUENCES) & set(ablation.VAL_SEQUENCES)
    train_scenes = {n.split("_")[0] for n in ablation.TRAIN_SEQUENCES}
    val_scenes = {n.split("_")[0] for n in ablation.VAL_SEQUENCES}
    assert not train_scenes & val_scenes  # held-out scenes, not just held-out sequences
    assert not (train_scenes | val_scenes) & set(TEST_SCENES)


def test_help_and_markdown():
    with pytest.raises(SystemExit) as exit_:
        ablation.parse_args(["--help"])
    assert exit_.value.code == 0
    scores = {"all": {m: 0.5 for m in ablation.METRICS}, "ell": {m: 0.25 for m in ablation.METRICS}}
    result = {"train": ["a"], "val": ["b"], "frames_per_sequence": 2, "machine": "m", "threads": 1,
              "variants": {"raw input (reference)": {"scores": scores},
                           "no-tv": {"scores": scores, "steps": 12, "train_wall_s": 90.0}}}
    md = ablation.render_markdown(result)
    row = next(line for line in md.splitlines() if line.startswith("| no-tv"))
    assert "| 12 | 1.5 |" in row and "0.2500" in row
