#!/usr/bin/env bash
# The fine-tuned candidates (docs/denoiser-dark.md, docs/dark-frames.md): the shipped clear-ir weights (the paper's
# network) fine-tuned on half-size frames (as `slam run` feeds them), on the data of recipes/denoise_data.sh, lr 3e-4
# on a 3-epoch cosine, with the candidate's own flags:
#   recipes/denoise_finetune.sh DATA RUNS clear-ir-fusion --prior fusion --sim-target nir --stop-after 1
#                     the shipped clear-ir-fusion.pt: a residual on ir-fusion's image toward the NIR target, its first
#                     epoch (recipes/clear_ir_fusion_install.sh copies it into denoise/weights/)
#   recipes/denoise_finetune.sh DATA RUNS nir --sim-target nir          the NIR target, one frame
#   recipes/denoise_finetune.sh DATA RUNS nir-tone --sim-target nir-tone   NIR structure at the grey target's tone
#   recipes/denoise_finetune.sh DATA RUNS prior --prior classical       a residual on the classical prior
#   recipes/denoise_finetune.sh DATA RUNS fusion --prior fusion --threads 2   a residual on ir-fusion's image
#   recipes/denoise_finetune.sh DATA RUNS control                       the same fine-tune without it
#   recipes/denoise_finetune.sh DATA RUNS temporal-1 --temporal-weight 1   the temporal term
#   recipes/denoise_finetune.sh DATA RUNS frames-2 --input-frames 2        each frame seen with the one before it
# Usage: recipes/denoise_finetune.sh DATA_DIR RUNS_DIR NAME [slam train-denoiser flags]   (later flags win, e.g.
#   --epochs 2; resumes where it stopped). The weights land in RUNS_DIR/NAME/.
set -euo pipefail
data=${1:?usage: recipes/denoise_finetune.sh DATA_DIR RUNS_DIR NAME [slam train-denoiser flags]}
runs=${2:?}
name=${3:?}
shift 3
cd "$(dirname "$0")/.."
out="$runs/$name"
resume=$([ -f "$out/checkpoint.pt" ] && echo --resume || true)
slam train-denoiser "$data"/*/ --model clear-ir --every 3 --crops-per-frame 2 --batch-size 4 --crop 128 --patience 3 \
    --seed 0 --threads 1 --epochs 3 --lr 3e-4 --exposure-mean 0.35 --image-scale 0.5 \
    --init-weights denoise/weights/clear-ir.pt "$@" --out "$out" $resume
sha256sum "$out/clear-ir.pt"
