#!/usr/bin/env bash
# The stage fingerprints (probe.py) of the first N paper100 trials under each instruction-set setting of run.sh.
#   bash experiments/cross_host/probe.sh [N]      # default N = 20; experiments/cross_host/records/<setting>/probe.jsonl
set -euo pipefail
cd "$(dirname "$0")/../.."
N="${1:-20}"
export ACTIVEGRASP_YCB_DIR="${ACTIVEGRASP_YCB_DIR:-$(cd .. && pwd)/shared/ycb}"
source experiments/cross_host/settings.sh
for name in native avx2 generic nofma; do
  out="experiments/cross_host/records/$name/probe.jsonl"
  mkdir -p "$(dirname "$out")"
  if [ -f "$out" ] && [ "$(wc -l < "$out")" -ge "$N" ]; then echo "== $name: done"; continue; fi
  echo "== $name probe $(date -u +%T)"
  env ${SETTINGS[$name]} .venv/bin/python -m experiments.cross_host.probe --trials "$N" > "$out.tmp" 2>/dev/null
  mv "$out.tmp" "$out"
done
echo "== done $(date -u +%T)"
