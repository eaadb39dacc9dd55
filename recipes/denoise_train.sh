#!/usr/bin/env bash
# Train the shipped denoisers on the data of recipes/denoise_data.sh, then install the weights into denoise/weights/.
# Usage: recipes/denoise_train.sh DATA_DIR RUNS_DIR MODEL [STOP_AFTER]   (MODEL: clear-ir or unet; about 12 CPU
# minutes an epoch with two runs side by side on 2 cores). STOP_AFTER ends the run after that many of the 6 scheduled
# epochs (the shipped weights: 4); running it again with a larger STOP_AFTER continues the same run exactly.
set -euo pipefail
data=${1:?usage: recipes/denoise_train.sh DATA_DIR RUNS_DIR MODEL}
runs=${2:?}
model=${3:?}
stop_after=${4:-6}
cd "$(dirname "$0")/.."
resume=()
[ -f "$runs/$model/checkpoint.pt" ] && resume=(--resume)
slam train-denoiser "$data"/*/ --model "$model" --out "$runs/$model" --epochs 6 --every 3 --crops-per-frame 2 \
    --batch-size 4 --crop 128 --lr 1e-3 --patience 3 --seed 0 --threads 1 --stop-after "$stop_after" "${resume[@]}"
cp "$runs/$model/$model.pt" "denoise/weights/$model.pt"
cp "$runs/$model/$model.json" "denoise/weights/$model.json"
sha256sum "denoise/weights/$model.pt"
