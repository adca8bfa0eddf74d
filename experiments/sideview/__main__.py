"""Issue 31's criterion on one table, with intervals: the headroom of the `sideview` protocol.

    python -m experiments.sideview [--table results/tables/v2/sideview.jsonl]

For one view-outcome table (``activegrasp bench table``): the no-view SR, a random table view, the cross-fitted
ceiling, the best fixed position and the naive ceiling, and the headroom figures of the criterion (on >= 100 trials,
ceiling - no view >= 20 points and random view - no view >= 5), with bootstrap 95 % intervals over trials; the outcome
mix of the grasps without and with a view; and the headroom by how much of the target the initial view saw (the
protocol's own visibility file). No simulator; seconds. The figures are the ones of ``experiments.headroom_v2``,
which compares two tables of one protocol.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.protocol import load_protocol, trial_list
from benchmarks.target_visibility import load_visibility
from benchmarks.view_table import load_table
from experiments.headroom_v2.__main__ import FIGURES, HEADROOM, bootstrap, figures, interval, outcome_mix

ROOT = Path(__file__).resolve().parents[2]
BANDS = ((0.0, 0.3), (0.3, 0.6), (0.6, 0.85))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=str(ROOT / "results/tables/v2/sideview.jsonl"))
    ap.add_argument("--draws", type=int, default=2000, help="bootstrap draws (default 2000)")
    a = ap.parse_args(argv)
    tab = load_table(a.table)
    trials = sorted(tab.outcomes)
    print(f"{tab.protocol}: `{tab.method}`, {len(trials)} trials\n")
    point = figures(tab, trials)
    boot = bootstrap([tab], trials, a.draws)[:, 0]
    print("| figure | SR |\n|---|---|")
    for j, name in enumerate(FIGURES):
        print(f"| {name} | {100 * point[j]:.1f} % |")
    print("\n| headroom (criterion) | points (95 % interval) |\n|---|---|")
    for name, j in HEADROOM:
        print(f"| {name} | {100 * (point[j] - point[0]):+.1f} ({interval(boot[:, j] - boot[:, 0])}) |")
    print(f"| best view - random view | {100 * (point[2] - point[1]):+.1f} ({interval(boot[:, 2] - boot[:, 1])}) |")
    print("\n| grasps | success | drop | fail | invalid | n |\n|---|---|---|---|---|---|")
    for row, c in outcome_mix(tab, set(trials)).items():
        n = sum(c.values())
        print(f"| {row} | " + " | ".join(f"{100 * c[o] / n:.0f} %" for o in ("success", "drop", "fail", "invalid"))
              + f" | {n} |")
    never = sum(1 for t in trials if tab.outcomes[t].max() == 0 and tab.no_view[t].max() == 0)
    print(f"\ntrials where no grasp succeeds (no view, every view, every seed): {never} of {len(trials)}")
    proto = load_protocol(tab.protocol)
    by_index = {t.index: t for t in trial_list(proto)}
    vis = load_visibility(proto.scene_dir, proto.target_visibility)
    print("\n| visible fraction from the initial view | trials | no view | random view | ceiling (cross-fitted) |\n"
          "|---|---|---|---|---|")
    for lo, hi in BANDS:
        sub = [t for t in trials if lo <= vis[by_index[t].scene][by_index[t].target] < hi]
        if sub:
            f = figures(tab, sub)
            print(f"| {lo:.2f} - {hi:.2f} | {len(sub)} | {100 * f[0]:.1f} % | {100 * f[1]:.1f} % | {100 * f[2]:.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
