#!/usr/bin/env bash
# End to end speed of `slam run --frontend clear-ir-fast` on 30 Hz recordings at 320x240 (issue 26's 10 frames/s
# target), with clear-ir beside it: renders the two 30 Hz test sequences once into DIR (default runs/e2e-speed,
# ~10 min of rendering), then prints bench/e2e_speed.py's table. Run it on a quiet machine: the figure is wall time.
#   recipes/e2e_speed.sh [DIR]
set -euo pipefail
DIR=${1:-runs/e2e-speed}
for seq in fb sq1; do
  out="$DIR/test-office_${seq}_ell_seed0_30hz"
  [ -f "$out/seq.bag" ] || python -m slam.cli sim --scene test-office --seq "$seq" --light ell --seed 0 --decimate 1 \
    --no-color --out "$out"
done
python -m bench.e2e_speed "$DIR"/test-office_{fb,sq1}_ell_seed0_30hz/seq.bag --frontends clear-ir-fast clear-ir \
  --out "$DIR/runs"
