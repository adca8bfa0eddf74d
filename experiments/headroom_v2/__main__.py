"""Headroom of one extra view under two grasp models, on the same table trials (issue 31 with issue 32's v2).

    python -m experiments.headroom_v2 [--a results/tables/occluded.jsonl] [--b results/tables/v2/occluded.jsonl]

Two view-outcome tables of one protocol (``activegrasp bench table``; the same trials, candidates and grasp seeds,
another grasp policy) on the trials both hold: for each, the no-view SR, a random table view, the cross-fitted
ceiling, the best fixed position and the naive ceiling; the headroom figures of issue 31's criterion (ceiling - no
view, random view - no view, fixed position - no view) with bootstrap 95 % intervals over trials; their paired
difference B - A; and the outcome mix (success, drop, fail, invalid) of the grasps without and with an extra view.
No simulator; seconds.
"""
from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from benchmarks.view_table import load_table
from benchmarks.view_table_stats import crossfit_best, crossfit_best_position, naive_best

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ("no view", "random view", "ceiling (cross-fitted)", "best fixed position (cross-fitted)", "naive ceiling")
HEADROOM = (("ceiling - no view", 2), ("random view - no view", 1), ("best fixed position - no view", 3))


def figures(tab, trials) -> np.ndarray:
    """The FIGURES of a table over these trials (the fixed position is a population figure: recomputed per draw)."""
    ys = [np.asarray(tab.outcomes[t], dtype=np.float64) for t in trials]
    nv = np.mean([np.mean(tab.no_view[t]) for t in trials])
    return np.array([nv, np.mean([y.mean() for y in ys]), np.mean([crossfit_best(y) for y in ys]),
                     crossfit_best_position(ys)[0], np.mean([naive_best(y) for y in ys])])


def bootstrap(tabs, trials, draws: int, seed: int = 0) -> np.ndarray:
    """(draws, tables, figures) over trials resampled with replacement (the same draw for every table: paired)."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(trials), (draws, len(trials)))
    return np.stack([[figures(tab, [trials[i] for i in row]) for tab in tabs] for row in idx])


def interval(x: np.ndarray) -> str:
    lo, hi = np.quantile(x, [0.025, 0.975])
    return f"{100 * lo:+.1f} to {100 * hi:+.1f}"


def outcome_mix(tab, trials) -> dict[str, Counter]:
    mix = {"no view": Counter(), "one extra view": Counter()}
    for r in tab.records:
        if int(r["trial"]) in trials:
            mix["no view"].update(r["table"]["no_view"]["outcomes"])
            for v in r["table"]["views"]:
                mix["one extra view"].update(v["outcomes"])
    return mix


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", default=str(ROOT / "results/tables/occluded.jsonl"), help="table A (default: v1's)")
    ap.add_argument("--b", default=str(ROOT / "results/tables/v2/occluded.jsonl"), help="table B (default: v2's)")
    ap.add_argument("--draws", type=int, default=2000, help="bootstrap draws (default 2000)")
    a = ap.parse_args(argv)
    tabs = [load_table(a.a), load_table(a.b)]
    if tabs[0].protocol != tabs[1].protocol:
        raise SystemExit(f"the tables are of two protocols: {tabs[0].protocol}, {tabs[1].protocol}")
    trials = sorted(set(tabs[0].outcomes) & set(tabs[1].outcomes))
    same = [t for t in trials if tabs[0].candidates[t] == tabs[1].candidates[t]]
    print(f"{tabs[0].protocol}: A `{tabs[0].method}`, B `{tabs[1].method}`; {len(trials)} trials in both "
          f"({len(same)} with the same candidates)\n")
    point = np.stack([figures(tab, trials) for tab in tabs])
    boot = bootstrap(tabs, trials, a.draws)
    print("| figure | A | B | B - A (95 % interval) |\n|---|---|---|---|")
    for j, name in enumerate(FIGURES):
        print(f"| {name} | {100 * point[0, j]:.1f} % | {100 * point[1, j]:.1f} % | "
              f"{100 * (point[1, j] - point[0, j]):+.1f} pts ({interval(boot[:, 1, j] - boot[:, 0, j])}) |")
    print("\n| headroom (criterion) | A (95 % interval) | B (95 % interval) | B - A (95 % interval) |\n|---|---|---|---|")
    for name, j in HEADROOM:
        h = point[:, j] - point[:, 0]
        hb = boot[:, :, j] - boot[:, :, 0]
        print(f"| {name} | {100 * h[0]:+.1f} pts ({interval(hb[:, 0])}) | {100 * h[1]:+.1f} pts ({interval(hb[:, 1])}) | "
              f"{100 * (h[1] - h[0]):+.1f} pts ({interval(hb[:, 1] - hb[:, 0])}) |")
    print("\n| grasps | table | success | drop | fail | invalid | n |\n|---|---|---|---|---|---|---|")
    for label, tab in zip("AB", tabs):
        for row, c in outcome_mix(tab, set(trials)).items():
            n = sum(c.values())
            print(f"| {row} | {label} | " + " | ".join(f"{100 * c[o] / n:.0f} %" for o in
                                                        ("success", "drop", "fail", "invalid")) + f" | {n} |")
    never = [sum(1 for t in trials if tab.outcomes[t].max() == 0 and tab.no_view[t].max() == 0) for tab in tabs]
    print(f"\ntrials where no grasp succeeds (no view, every view, every seed): A {never[0]}, B {never[1]} of {len(trials)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
