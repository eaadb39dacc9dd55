#!/usr/bin/env bash
# Train the shipped denoisers on the data of recipes/denoise_data.sh, then install the weights into denoise/weights/.
# Usage: recipes/denoise_train.sh DATA_DIR RUNS_DIR MODEL   (MODEL: clear-ir or unet; CPU, about 45 minutes each)
set -euo pipefail
data=${1:?usage: recipes/denoise_train.sh DATA_DIR RUNS_DIR MODEL}
runs=${2:?}
model=${3:?}
cd "$(dirname "$0")/.."
resume=()
[ -f "$runs/$model/checkpoint.pt" ] && resume=(--resume)
slam train-denoiser "$data"/*/ --model "$model" --out "$runs/$model" --epochs 6 --every 3 --crops-per-frame 2 \
    --batch-size 4 --crop 128 --lr 1e-3 --patience 3 --seed 0 --threads 1 "${resume[@]}"
cp "$runs/$model/$model.pt" "denoise/weights/$model.pt"
cp "$runs/$model/$model.json" "denoise/weights/$model.json"
sha256sum "denoise/weights/$model.pt"
