"""How much of the benchmark's ECE a monotone recalibration of p_S would remove (issue 32, item 4; diagnostic).

    python -m experiments.recalibration [results/paper100/paper100.jsonl results/paper400/paper400.jsonl ...]

For every method of the records with probabilities, its executed grasps' p_S and outcomes (success or not), and
each post-hoc calibrator of :mod:`policies.grasping.ebm.calibrators` scored by 5-fold cross-validation over the
trials (fitted on four fifths, scored on the rest). The benchmark's YCB trials are the evaluation set, so a
calibrator fitted here would be in-domain: this says how far calibration alone can go, not what to ship (issue 32
asks for a fit on clutter of training objects). No simulator; seconds.
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from benchmarks.records import read_jsonl
from policies.grasping.ebm.calibrators import cross_validated

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = [ROOT / "results/paper100/paper100.jsonl", ROOT / "results/paper400/paper400.jsonl"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="*", default=[str(p) for p in DEFAULT])
    ap.add_argument("--min-grasps", type=int, default=80, help="skip methods with fewer executed grasps")
    a = ap.parse_args(argv)
    print("| records | method | executed grasps | success | mean p_S | ECE as is | ECE platt (CV) | ECE isotonic (CV) | "
          "NLL as is / platt / isotonic |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in a.records:
        by = defaultdict(list)
        for r in read_jsonl(path):
            if r.get("p_success") is not None and r["outcome"] in ("success", "drop", "fail"):
                by[r["method"]].append((float(r["p_success"]), r["outcome"] == "success"))
        for method in sorted(by):
            if len(by[method]) < a.min_grasps:
                continue
            p, y = (np.array(v) for v in zip(*by[method]))
            cv = cross_validated(p, y.astype(float), folds=5, seed=0)
            print(f"| {Path(path).stem} | {method} | {len(p)} | {y.mean():.3f} | {p.mean():.3f} | {cv['none']['ece']:.3f} | "
                  f"{cv['platt']['ece']:.3f} | {cv['isotonic']['ece']:.3f} | {cv['none']['nll']:.3f} / "
                  f"{cv['platt']['nll']:.3f} / {cv['isotonic']['nll']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
