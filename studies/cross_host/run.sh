#!/usr/bin/env bash
# Rerun the first N committed paper100 trials of two methods under instruction-set settings that emulate other
# CPUs, one results folder per setting (resumable: the runner skips trials already recorded).
#   bash studies/cross_host/run.sh [N]        # default N = 20; outputs in studies/cross_host/records/<setting>/
set -euo pipefail
cd "$(dirname "$0")/../.."
N="${1:-20}"
PY=.venv/bin/python
export ACTIVEGRASP_YCB_DIR="${ACTIVEGRASP_YCB_DIR:-$(cd .. && pwd)/shared/ycb}"
source studies/cross_host/settings.sh
for name in native avx2 generic nofma; do
  for method in random+antipodal random+ebm-centred; do
    echo "== $name $method $(date -u +%T)"
    env ${SETTINGS[$name]} $PY -m benchmarks.cli bench run --protocol paper100 --methods "$method" \
      --limit "$N" --workers 1 --no-progress --no-table --out "studies/cross_host/records/$name"
  done
done
echo "== done $(date -u +%T)"
