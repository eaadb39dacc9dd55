#!/usr/bin/env bash
# Train the shipped denoisers on the data of recipes/denoise_data.sh, then install the weights into denoise/weights/.
# Usage: recipes/denoise_train.sh DATA_DIR RUNS_DIR MODEL   (MODEL: clear-ir or unet)
# Stage 1 (RUNS_DIR/MODEL): 6 scheduled epochs without input normalisation, stopped after 5 (about 12 CPU minutes an
#   epoch with two runs side by side on 2 cores). Alone it restores lit frames but answers LL/ELL with flat grey.
# Stage 2 (RUNS_DIR/MODEL-ft): stage 1's weights fine-tuned with exposure normalisation (denoise/exposure.py) on a
#   fresh 3-epoch cosine schedule; these are the shipped weights. Both stages resume where they stopped.
set -euo pipefail
data=${1:?usage: recipes/denoise_train.sh DATA_DIR RUNS_DIR MODEL}
runs=${2:?}
model=${3:?}
cd "$(dirname "$0")/.."
common=(--model "$model" --every 3 --crops-per-frame 2 --batch-size 4 --crop 128 --patience 3 --seed 0 --threads 1)
resume() { [ -f "$1/checkpoint.pt" ] && echo --resume || true; }
slam train-denoiser "$data"/*/ "${common[@]}" --out "$runs/$model" --epochs 6 --stop-after 5 --lr 1e-3 \
    --exposure-mean off $(resume "$runs/$model")
slam train-denoiser "$data"/*/ "${common[@]}" --out "$runs/$model-ft" --epochs 3 --lr 5e-4 --exposure-mean 0.35 \
    --init-weights "$runs/$model/$model.pt" $(resume "$runs/$model-ft")
cp "$runs/$model-ft/$model.pt" "denoise/weights/$model.pt"
cp "$runs/$model-ft/$model.json" "denoise/weights/$model.json"
sha256sum "denoise/weights/$model.pt"
