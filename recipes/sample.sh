#!/usr/bin/env bash
# The bundled sample: 6 s of SQ1 in the reserved test room at extreme low light, 10 fps, IR1 + depth, bz2 chunks.
# Deterministic: running this again gives the same bytes (compare with data/sample/SHA256SUMS).
set -euo pipefail
cd "$(dirname "$0")/.."
out=data/sample/test-office_sq1_ell
tmp=$(mktemp -d)
slam sim --scene test-office --seq sq1 --light ell --decimate 3 --max-frames 60 --no-color --compression bz2 \
    --seed 0 --out "$tmp"
mkdir -p "$out"
cp "$tmp/seq.bag" "$tmp/groundtruth.tum" "$tmp/meta.json" "$out/"
rm -rf "$tmp"
(cd "$out" && sha256sum seq.bag groundtruth.tum > SHA256SUMS && cat SHA256SUMS)
