"""ECE of recorded benchmark grasps under a calibrator fitted elsewhere (issue 32, item 4).

    python -m experiments.ebm_v2.apply_calibrator --model /tmp/ebm_v2_platt.pt \
        --results experiments/ebm_v2/results/paper400.jsonl --methods random+ebm-v2-centred

The grasp policy applies a model file's ``meta["calibrator"]`` to p_S *after* ranking
(``policies.grasping.ebm.policy``), so what a selector that does not read p_S (random, FisherRF, Breyer) and the
grasp policy do is the same with or without it: the recorded trials of the uncalibrated file are the trials of the
calibrated one, and only their p_S changes. This applies the map to each executed grasp's recorded p_S and prints
the benchmark's ECE (``benchmarks.stats.expected_calibration_error``) before and after, with the mean p_S against
the success rate. ActiveGrasp's gain reads the reported p_S (its entropy), so a calibrator changes its choices:
its rows are left out here, and only a rerun shows them.
"""
from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> int:
    import torch

    from benchmarks.records import latest_records, read_results
    from benchmarks.stats import expected_calibration_error
    from policies.grasping.ebm.calibrators import Calibrator

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True, help="a model file whose meta holds a calibrator")
    ap.add_argument("--results", nargs="+", required=True, help="results files or folders")
    ap.add_argument("--methods", nargs="+", required=True, help="methods whose executed grasps to rescore")
    a = ap.parse_args(argv)
    meta = torch.load(a.model, map_location="cpu", weights_only=True)["meta"]
    cal = Calibrator.from_dict(meta["calibrator"])
    print(f"{a.model}: {cal.kind} calibrator {cal.params} fitted on {cal.fitted_on} grasps")
    print("| records | method | executed grasps | SR | mean p_S | ECE | mean p_S, calibrated | ECE, calibrated |")
    print("|---|---|---|---|---|---|---|---|")
    for res in a.results:
        recs = latest_records(read_results(res)).values()
        for m in a.methods:
            # the report's rule (ECE n): every record with the executed grasp's p_S, success against the rest
            ex = [r for r in recs if r["method"] == m and r.get("p_success") is not None and r.get("outcome") != "error"]
            if not ex:
                print(f"| {res} | {m} | 0 | - | - | - | - | - |")
                continue
            p = np.array([r["p_success"] for r in ex], dtype=np.float64)
            y = np.array([r["outcome"] == "success" for r in ex])
            q = cal(p)
            print(f"| {res} | {m} | {len(ex)} | {y.mean():.3f} | {p.mean():.3f} | {expected_calibration_error(p, y):.3f} "
                  f"| {q.mean():.3f} | {expected_calibration_error(q, y):.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
