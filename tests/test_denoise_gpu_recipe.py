"""recipes/denoise_train_gpu.sh in its CPU smoke-test mode (DENOISE_GPU_TINY=1) on two tiny simulated sequences: it
trains the shipped clear-ir recipe, writes weights, record and checkpoint, and the same command resumes."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import slam.cli
from denoise.registry import make_denoiser
from denoise.weights import load_weights

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "recipes" / "denoise_train_gpu.sh"


def run_recipe(data, runs, *flags, gpus=1):
    env = dict(os.environ, DENOISE_GPU_TINY="1", GPUS=str(gpus), PYTHON=sys.executable, OMP_NUM_THREADS="1",
               PYTHONPATH=str(ROOT))
    return subprocess.run(["bash", str(RECIPE), str(data), str(runs), *flags], env=env, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Two tiny sequences as recipes/denoise_data.sh writes them (IR lit by the room, colour with the lights on)."""
    root = tmp_path_factory.mktemp("data")
    for i, (scene, light) in enumerate((("office-1", "ll"), ("lab-1", "ell"))):
        assert slam.cli.main(["sim", "--scene", scene, "--seq", "fb", "--light", light, "--color-light", "well-lit",
                              "--seed", str(i), "--decimate", "10", "--max-frames", "2",
                              "--out", str(root / f"{scene}_{light}")]) == 0
    return root


@pytest.mark.slow
def test_gpu_recipe_trains_the_shipped_recipe_on_the_cpu_and_resumes(data, tmp_path):
    first = run_recipe(data, tmp_path / "runs")
    assert first.returncode == 0, first.stderr[-3000:]
    out = tmp_path / "runs" / "clear-ir-gpu"
    record = json.loads((out / "clear-ir.json").read_text())
    assert record["epochs_run"] == 1 and record["world_size"] == 1 and (out / "checkpoint.pt").is_file()
    command = record["command"]
    for flag in ("--device cpu", "--image-scale 0.5", "--exposure-mean 0.35", "--model clear-ir",
                 "--init-weights denoise/weights/clear-ir.pt"):
        assert flag in command
    assert record["sha256"] in first.stdout  # the recipe prints the weights' sha256
    assert make_denoiser("clear-ir", out / "clear-ir.pt").name == "clear-ir"
    assert not load_weights(out / "clear-ir.pt", "clear-ir").config.prior  # the shipped design: the paper's network
    again = run_recipe(data, tmp_path / "runs", "--epochs", "2")
    assert again.returncode == 0, again.stderr[-3000:]
    record = json.loads((out / "clear-ir.json").read_text())
    assert record["epochs_run"] == 2 and "--resume" in record["command"]


def test_gpu_recipe_without_a_gpu_says_so(tmp_path):
    env = dict(os.environ, PYTHON=sys.executable, GPUS="0")
    proc = subprocess.run(["bash", str(RECIPE), str(tmp_path), str(tmp_path / "runs")], env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "no CUDA GPU here" in proc.stderr and not (tmp_path / "runs").exists()


@pytest.mark.slow
def test_gpu_recipe_runs_one_process_per_gpu_under_torchrun(data, tmp_path):
    # two CPU processes (gloo) stand in for two GPUs; each takes a batch of its own
    proc = run_recipe(data, tmp_path / "runs", "--crops-per-frame", "2", gpus=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads((tmp_path / "runs" / "clear-ir-gpu" / "clear-ir.json").read_text())
    assert record["world_size"] == 2 and record["command"].startswith("torchrun --nproc_per_node=2 -m slam.cli ")
