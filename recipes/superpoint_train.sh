#!/usr/bin/env bash
# Train the shipped SuperPoint (frontend/weights/superpoint_joint.pth) the SuperPoint way, sized for a 2-core CPU:
# MagicPoint on synthetic shapes (2000 steps), homographic adaptation (24 warps) of every 20th frame of the training
# data of recipes/denoise_data.sh in three views (raw IR, CLEAR-IR output, clean target) at half resolution, then
# detector + descriptor on warped pairs (2500 steps). Resumable: run it again after an interruption.
# Usage: recipes/superpoint_train.sh DATA_DIR RUNS_DIR
set -euo pipefail
data=${1:?usage: recipes/superpoint_train.sh DATA_DIR RUNS_DIR}
runs=${2:?usage: recipes/superpoint_train.sh DATA_DIR RUNS_DIR}
cd "$(dirname "$0")/.."
slam train-features --stage shapes --out "$runs" --steps 2000 --batch-size 8 --threads 2 --checkpoint-every 250 \
    --seed 0 --resume
slam train-features --stage joint --out "$runs" --init "$runs/superpoint_shapes.pth" --recordings "$data"/*/ \
    --every 20 --scale 0.5 --homographies 24 --steps 2500 --batch-size 4 --threads 2 --checkpoint-every 100 \
    --seed 0 --resume
cp "$runs/superpoint_joint.pth" "$runs/superpoint_joint.pth.json" frontend/weights/
