#!/usr/bin/env bash
# The half-size fine-tune of recipes/denoise_finetune.sh (started from the shipped clear-ir.pt, half-size frames,
# exposure mean 0.35; add --prior classical for the prior candidate) on GPUs, in at most 10 minutes:
# every frame of the data instead of every third, 8 crops a frame instead of 2, batches of 16 instead of 4 (lr
# scaled by the square root of the batch, as for Adam: Malladi et al. 2022), 12 scheduled epochs instead of 3. A
# checkpoint is written after every epoch; the invocation ends before an epoch that would end past 9.5 minutes
# (data loading counts), and running the same command again resumes it (the schedule still spans 12 epochs).
# With several GPUs it runs one process per GPU under torchrun (DistributedDataParallel, nccl); the batch is per
# process.
# Usage: recipes/denoise_train_gpu.sh DATA_DIR RUNS_DIR [slam train-denoiser flags]   (DATA_DIR as
#   recipes/denoise_data.sh writes it; later flags win, e.g. --epochs 20). The weights land in RUNS_DIR/clear-ir-gpu/.
# Expected time: reading and pairing recipes/denoise_data.sh's 42 sequences (1680 frames) takes 1-2 minutes of CPU
#   in each process; the epochs then run until the 9.5-minute mark. Not yet timed on a GPU: the first GPU run's
#   log.csv and clear-ir.json (epochs_run) give the epochs that fit, to set --epochs by.
# DENOISE_GPU_TINY=1: a smoke test on the CPU (1 epoch of 32-pixel crops, batches of 2), seconds on a couple of
#   small sequences; with GPUS=2 as two processes under torchrun (gloo). GPUS=N overrides the GPU count; PYTHON the
#   interpreter.
set -euo pipefail
data=${1:?usage: recipes/denoise_train_gpu.sh DATA_DIR RUNS_DIR [slam train-denoiser flags]}
runs=${2:?usage: recipes/denoise_train_gpu.sh DATA_DIR RUNS_DIR [slam train-denoiser flags]}
shift 2
cd "$(dirname "$0")/.."
python=${PYTHON:-python}
out="$runs/clear-ir-gpu"
if [ "${DENOISE_GPU_TINY:-0}" = 1 ]; then
  gpus=${GPUS:-1}
  sizes=(--device cpu --threads 1 --epochs 1 --batch-size 2 --crop 32 --crops-per-frame 1)
else
  gpus=${GPUS:-$("$python" -c "import torch; print(torch.cuda.device_count())")}
  if [ "$gpus" -lt 1 ]; then
    echo "recipes/denoise_train_gpu.sh: no CUDA GPU here (DENOISE_GPU_TINY=1 for the CPU)" >&2
    exit 2
  fi
  threads=$(( $(nproc) / gpus > 1 ? $(nproc) / gpus : 1 ))
  sizes=(--device cuda --threads "$threads" --epochs 12 --batch-size 16 --crop 128 --crops-per-frame 8
         --stop-after-minutes 9.5)
fi
launch=("$python" -m slam.cli)
[ "$gpus" -gt 1 ] && launch=("$python" -m torch.distributed.run --standalone --nproc_per_node "$gpus" -m slam.cli)
resume=$([ -f "$out/checkpoint.pt" ] && echo --resume || true)
"${launch[@]}" train-denoiser "$data"/*/ --model clear-ir --every 1 --patience 3 --seed 0 --lr 6e-4 \
    --exposure-mean 0.35 --image-scale 0.5 --init-weights denoise/weights/clear-ir.pt "${sizes[@]}" "$@" \
    --out "$out" $resume
sha256sum "$out/clear-ir.pt"
