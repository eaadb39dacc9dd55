#!/usr/bin/env bash
# Retrain SuperPoint on ALIKED-t16's detections (docs/features-learned.md, "SuperPoint on ALIKED's labels"): every
# 4th frame of the 42 simulated training recordings of recipes/denoise_data.sh at 320×240, as CLEAR-IR output and as
# its clean target, labelled by ALIKED on the clean one (cached in RUNS_DIR/aliked_labels.npz), 600 steps of 4 pairs
# from the previous shipped file (commit 2b8089c, sha256 checked). Needs the learned extra (recipes/install_learned.sh)
# and a git checkout. Its result did not beat the shipped file, so nothing is copied into frontend/weights/. Resumable.
# Usage: recipes/superpoint_aliked_train.sh DATA_DIR RUNS_DIR
set -euo pipefail
data=${1:?usage: recipes/superpoint_aliked_train.sh DATA_DIR RUNS_DIR}
runs=${2:?usage: recipes/superpoint_aliked_train.sh DATA_DIR RUNS_DIR}
cd "$(dirname "$0")/.."
init="$runs/superpoint_joint_v1.pth"
mkdir -p "$runs"
[ -f "$init" ] || git show 2b8089c:frontend/weights/superpoint_joint.pth > "$init"
echo "5201f98e502f1fff371a44d15575e9328d923fe791950203680b7421fc6664c5  $init" | sha256sum --check --quiet
nice -n 10 slam train-features --stage aliked-labels --out "$runs" --init "$init" --recordings "$data"/*/ \
    --every 4 --scale 0.5 --steps 600 --batch-size 4 --threads 1 --checkpoint-every 50 --seed 0 --resume
