#!/usr/bin/env bash
# Rerun the first N committed paper100 trials of two methods under instruction-set settings that emulate other
# CPUs, one results folder per setting (resumable: the runner skips trials already recorded).
#   bash studies/cross_host/run.sh [N]        # default N = 20; outputs in out/cross_host/<setting>/
set -euo pipefail
cd "$(dirname "$0")/../.."
N="${1:-20}"
PY=.venv/bin/python
export ACTIVEGRASP_YCB_DIR="${ACTIVEGRASP_YCB_DIR:-$(cd .. && pwd)/shared/ycb}"
declare -A SETTINGS=(
  [native]=""
  [avx2]="ATEN_CPU_CAPABILITY=avx2 MKL_ENABLE_INSTRUCTIONS=AVX2 NUMBA_CPU_NAME=haswell OPENBLAS_CORETYPE=Haswell"
  [generic]="ATEN_CPU_CAPABILITY=default MKL_ENABLE_INSTRUCTIONS=SSE4_2 NUMBA_CPU_NAME=generic OPENBLAS_CORETYPE=Nehalem"
)
for name in native avx2 generic; do
  for method in random+antipodal random+ebm-centred; do
    echo "== $name $method $(date -u +%T)"
    env ${SETTINGS[$name]} $PY -m benchmarks.cli bench run --protocol paper100 --methods "$method" \
      --limit "$N" --workers 1 --no-progress --no-table --out "out/cross_host/$name"
  done
done
echo "== done $(date -u +%T)"
