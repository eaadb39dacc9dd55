#!/usr/bin/env bash
# The temporal-term candidate (README, "What limits CLEAR-IR in the dark"): the shipped clear-ir weights fine-tuned on
# half-size frames (as `slam run` feeds them) with --temporal-weight, on the data of recipes/denoise_data.sh.
# Usage: recipes/denoise_temporal.sh DATA_DIR RUNS_DIR [WEIGHT [EPOCHS]]   (defaults 1.0 and 3; about 21 CPU minutes an
#   epoch with a second run beside it on 2 cores; resumes where it stopped). The weights land in RUNS_DIR/temporal-W/.
set -euo pipefail
data=${1:?usage: recipes/denoise_temporal.sh DATA_DIR RUNS_DIR [WEIGHT [EPOCHS]]}
runs=${2:?}
weight=${3:-1.0}
epochs=${4:-3}
cd "$(dirname "$0")/.."
out="$runs/temporal-$weight"
resume=$([ -f "$out/checkpoint.pt" ] && echo --resume || true)
slam train-denoiser "$data"/*/ --model clear-ir --every 3 --crops-per-frame 2 --batch-size 4 --crop 128 --patience 3 \
    --seed 0 --threads 1 --epochs "$epochs" --lr 3e-4 --exposure-mean 0.35 --image-scale 0.5 \
    --init-weights denoise/weights/clear-ir.pt --temporal-weight "$weight" --out "$out" $resume
sha256sum "$out/clear-ir.pt"
