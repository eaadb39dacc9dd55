#!/usr/bin/env bash
# Training data for Zero-DCE: dark colour frames, which is all it learns from (zero-reference losses, no targets).
# Ten training scenes × LL and ELL, the colour stream rendered under the same dark room lighting as the IR (no
# --color-light), so it is dim and noisy as the robot would record it; short decimated sequences for variety.
# Usage: recipes/zero_dce_data.sh OUT_DIR   (600 frames, about 4 CPU minutes; deterministic)
set -euo pipefail
out=${1:?usage: recipes/zero_dce_data.sh OUT_DIR}
seqs=(sq1 fb sq2)
i=0
for scene in office-1 office-2 office-3 office-4 lab-1 lab-2 lab-3 warehouse-1 warehouse-2 warehouse-3; do
  for light in ll ell; do
    seq=${seqs[$((i % 3))]}
    dir="$out/${scene}_${seq}_${light}"
    [ -f "$dir/meta.json" ] || nice -n 5 slam sim --scene "$scene" --seq "$seq" --light "$light" \
        --seed "$((100 + i))" --decimate 10 --max-frames 30 --out "$dir"
    i=$((i + 1))
  done
done
