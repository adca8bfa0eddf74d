#!/usr/bin/env bash
# Rerun the first N committed paper100 trials of two methods under instruction-set settings that emulate other
# CPUs, one results folder per setting (resumable: the runner skips trials already recorded).
#   bash experiments/cross_host/run.sh [N]        # default N = 20; outputs in experiments/cross_host/records/<setting>/
set -euo pipefail
cd "$(dirname "$0")/../.."
N="${1:-20}"
PY=.venv/bin/python
export ACTIVEGRASP_YCB_DIR="${ACTIVEGRASP_YCB_DIR:-$(cd .. && pwd)/shared/ycb}"
source experiments/cross_host/settings.sh
for name in native avx2 generic nofma; do
  for method in random+antipodal random+ebm-centred; do
    out="experiments/cross_host/records/$name"
    # --limit caps the trials run in a sitting, so a resumed sitting asks only for the rest of the first N
    left=$($PY -c "import json,sys,pathlib; f=pathlib.Path('$out/paper100.jsonl'); done={json.loads(l)['trial'] for l in (f.read_text().splitlines() if f.exists() else []) if json.loads(l)['method']=='$method'}; print(sum(t not in done for t in range($N)))")
    echo "== $name $method: $left of the first $N trials to run $(date -u +%T)"
    [ "$left" -gt 0 ] || continue
    env ${SETTINGS[$name]} $PY -m benchmarks.cli bench run --protocol paper100 --methods "$method" \
      --limit "$left" --workers 1 --no-progress --no-table --out "$out"
  done
done
echo "== done $(date -u +%T)"
