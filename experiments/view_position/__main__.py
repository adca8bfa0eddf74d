"""Where the view is: SR by table position, and each scored selector against a random table view on the same trials.

    python -m experiments.view_position [--table results/tables/occluded.jsonl]

The env orders the candidate views from the top of the view cap down (a spherical Fibonacci lattice by height),
so a table trial's spread candidates, in order, run from the view from above to the lowest one. Prints the SR of
each position over the trials, and for every selector of the table's choices file the paired difference between
its chosen view's rate and the trial's mean over its candidates (a random table view), with a bootstrap 95 %
interval over trials, and which positions it chose. No simulator; seconds.
"""
from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from benchmarks.view_table import load_table
from benchmarks.view_table_scores import choices_path, read_choices

ROOT = Path(__file__).resolve().parents[2]


def bootstrap(d: np.ndarray, rng, draws: int = 20000) -> tuple[float, float]:
    means = d[rng.integers(0, len(d), (draws, len(d)))].mean(axis=1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=str(ROOT / "results/tables/occluded.jsonl"))
    a = ap.parse_args(argv)
    tab = load_table(a.table)
    rng = np.random.default_rng(0)
    ts = sorted(tab.outcomes)
    k = Counter(len(tab.candidates[t]) for t in ts).most_common(1)[0][0]
    full = [t for t in ts if len(tab.candidates[t]) == k]
    Y = np.stack([np.asarray(tab.outcomes[t], dtype=np.float64) for t in full])
    nv = np.array([np.asarray(tab.no_view[t], dtype=np.float64).mean() for t in full])
    print(f"{tab.protocol} `{tab.method}`: {len(full)} trials with {k} candidates\n")
    print("| position (0 = from above) | " + " | ".join(str(i) for i in range(k)) + " | no view |")
    print("|---|" + "---|" * (k + 1))
    print("| SR | " + " | ".join(f"{100 * v:.1f} %" for v in Y.mean(axis=(0, 2))) + f" | {100 * nv.mean():.1f} % |")
    top = Y[:, 0].mean(axis=1) - nv
    lo, hi = bootstrap(top, rng)
    print(f"\nthe view from above - no view: {100 * top.mean():+.1f} pts (95 % {100 * lo:+.1f} to {100 * hi:+.1f}; "
          "the position is fixed in advance: from above)\n")
    print("| selector | trials | chosen view - random table view | 95 % interval | positions chosen |")
    print("|---|---|---|---|---|")
    for name, ch in sorted(read_choices(choices_path(a.table), tab).items()):
        d, pos = [], Counter()
        for t, c in ch.items():
            y = np.asarray(tab.outcomes[t], dtype=np.float64)
            i = list(tab.candidates[t]).index(c)
            d.append(y[i].mean() - y.mean())
            pos[i] += 1
        d = np.array(d)
        lo, hi = bootstrap(d, rng)
        print(f"| {name} | {len(d)} | {100 * d.mean():+.1f} pts | {100 * lo:+.1f} to {100 * hi:+.1f} | "
              + ", ".join(f"{i}: {n}" for i, n in sorted(pos.items())) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
