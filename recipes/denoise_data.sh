#!/usr/bin/env bash
# Training data for the denoisers: simulator sequences of every training scene at the three lighting levels, each a
# paired capture (IR as lit by the room and the projector; colour rendered with the room lights on, the target).
# Usage: recipes/denoise_data.sh OUT_DIR   (about 10 minutes on 2 cores; deterministic)
set -euo pipefail
out=${1:?usage: recipes/denoise_data.sh OUT_DIR}
seqs=(sq1 fb sq2)
i=0
for scene in office-1 office-2 office-3 office-4 office-5 office-6 lab-1 lab-2 lab-3 lab-4 \
             warehouse-1 warehouse-2 warehouse-3 warehouse-4; do
  for light in ell ll well-lit; do
    seq=${seqs[$((i % 3))]}
    dir="$out/${scene}_${seq}_${light}"
    [ -f "$dir/meta.json" ] || slam sim --scene "$scene" --seq "$seq" --light "$light" --color-light well-lit \
        --seed "$i" --decimate 10 --max-frames 40 --out "$dir"
    i=$((i + 1))
  done
done
