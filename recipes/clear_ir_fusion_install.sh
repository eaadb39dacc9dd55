#!/usr/bin/env bash
# The shipped clear-ir-fusion weights: recipes/denoise_finetune.sh's fusion + NIR-target candidate, its first epoch
# (docs/denoiser-dark.md), trained on the data of recipes/denoise_data.sh and installed under the model's own name.
# Usage: recipes/clear_ir_fusion_install.sh DATA_DIR RUNS_DIR   (about 10 minutes on 2 cores; deterministic)
set -euo pipefail
data=${1:?usage: recipes/clear_ir_fusion_install.sh DATA_DIR RUNS_DIR}
runs=${2:?}
cd "$(dirname "$0")/.."
recipes/denoise_finetune.sh "$data" "$runs" clear-ir-fusion --prior fusion --sim-target nir --stop-after 1
python - "$runs/clear-ir-fusion" <<'PY'
import json, shutil, sys
from pathlib import Path
run = Path(sys.argv[1])
record = json.loads((run / "clear-ir.json").read_text())
record.update(model="clear-ir-fusion", weights="clear-ir-fusion.pt",
              note="trained as --model clear-ir --prior fusion; installed under its own name")
shutil.copyfile(run / "clear-ir.pt", "denoise/weights/clear-ir-fusion.pt")
Path("denoise/weights/clear-ir-fusion.json").write_text(json.dumps(record, indent=2) + "\n")
PY
sha256sum denoise/weights/clear-ir-fusion.pt
