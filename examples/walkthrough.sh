#!/usr/bin/env bash
# The whole flow on the simulated rig, as far as clothcli has it; no robot, no set-up beyond the README's.
#
#   bash examples/walkthrough.sh [DATA_DIR]      (default: a fresh temporary folder, kept for you to look at)
#
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
clothcli="${CLOTHCLI:-$repo/.venv/bin/clothcli}"
export CLOTHCLI_DATA="${1:-$(mktemp -d -t clothcli-walkthrough.XXXXXX)}"
step() { printf '\n\033[1m$ clothcli %s\033[0m\n' "$*"; "$clothcli" "$@"; }

echo "dataset: $CLOTHCLI_DATA"

# 1. collect: five gripping iterations on simulated garment 42, then a second garment
step collect --garment 42 --iterations 5 --seed 1
step collect --garment 7 --iterations 3 --seed 2
step data info

# 2. review: accept the automatic contact verdict for everything not yet reviewed
step review --accept-auto

# 3. label: a person's labels (they win over the simulator's ground truth), a CSV of five more garments
step label --schema
step label 42 thickness=2 textile=denim season=winter
step label 42 thick=thin                      # relabel: the history keeps both
step label --history 42
if "$clothcli" label 42 thickness=9; then echo "expected a refusal" >&2; exit 1; fi
step label --import "$here/labels.csv" --kind person --new   # garments 101-105 are new: --new creates them
step label --show
step label --export "$CLOTHCLI_DATA/labels.csv"

# 4. the store: verify every file against the catalog, rebuild the index from the files
step data check
step data reindex
step data info

# 5. a small simulated dataset (8 garments x 6 iterations at 320x240) to learn on
step sim dataset --preset small --seed 0
step data info

# 6. learn: the tactile image network and the depth (grip success) network, compact architecture
#    (3 epochs on 48 iterations shows the flow, not accuracy: see the README for the benchmark)
step train tactile --epochs 3 --workers 0
step train depth --epochs 3 --workers 0
step eval "$CLOTHCLI_DATA/models/tactile" --markdown "$CLOTHCLI_DATA/table2.md"
step eval "$CLOTHCLI_DATA/models/depth"

# 7. infer on one recording, then explore garment 42 closed loop (depth net picks, tactile net re-tries)
first="$(find "$CLOTHCLI_DATA/recordings" -name 'iter_0000.h5' | sort | head -n 1)"
step infer "$first" --model "$CLOTHCLI_DATA/models/tactile"
step explore --garment 42 --tactile-model "$CLOTHCLI_DATA/models/tactile" \
    --depth-model "$CLOTHCLI_DATA/models/depth" --max-trials 3
step data check
echo
echo "done: everything is in $CLOTHCLI_DATA"
