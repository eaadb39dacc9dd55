#!/usr/bin/env bash
# Train the shipped Zero-DCE on the dark colour frames of recipes/zero_dce_data.sh (zero-reference losses, no
# targets), then install the weights and their record (command, seed, sha256) into denoise/weights/.
# Usage: recipes/zero_dce_train.sh DATA_DIR RUNS_DIR   (5 epochs of 128-pixel crops, about 11 CPU minutes on one
# thread; deterministic for the seed). Running it again after an interruption continues the same run exactly.
set -euo pipefail
data=${1:?usage: recipes/zero_dce_train.sh DATA_DIR RUNS_DIR}
runs=${2:?usage: recipes/zero_dce_train.sh DATA_DIR RUNS_DIR}
cd "$(dirname "$0")/.."
resume=()
[ -f "$runs/zero-dce/checkpoint.pt" ] && resume=(--resume)
nice -n 5 slam train-denoiser "$data"/*/ --model zero-dce --out "$runs/zero-dce" --epochs 5 --every 2 \
    --crops-per-frame 4 --batch-size 8 --crop 128 --lr 1e-3 --patience 3 --seed 0 --threads 1 "${resume[@]}"
cp "$runs/zero-dce/zero-dce.pt" denoise/weights/zero-dce.pt
cp "$runs/zero-dce/zero-dce.json" denoise/weights/zero-dce.json
sha256sum denoise/weights/zero-dce.pt
