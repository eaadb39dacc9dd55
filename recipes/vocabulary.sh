#!/usr/bin/env bash
# The shipped ORB place-recognition vocabulary (slam/vocabularies/orb.npz): 1000 words from every 5th frame of the
# training data of recipes/denoise_data.sh, preprocessed with ir-classical. Usage: recipes/vocabulary.sh DATA_DIR
set -euo pipefail
data=${1:?usage: recipes/vocabulary.sh DATA_DIR}
cd "$(dirname "$0")/.."
slam build-vocabulary "$data"/*/ --features orb --frontend ir-classical --k 1000 --every 5 --seed 0
