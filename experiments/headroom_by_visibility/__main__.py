"""Headroom of one extra view by how much of the target the initial view sees (issue 31).

    python -m experiments.headroom_by_visibility [--table results/tables/oneview.jsonl]

Joins a view-outcome table (``activegrasp bench table``) with the committed visible fractions of
``assets/scenes/ycb/visibility.json`` (``benchmarks.target_visibility``) and prints, per visibility band of the
trial's target, the no-view SR, the random-view SR, the cross-fitted ceiling and the naive ceiling. No simulator.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from benchmarks.view_table import load_table
from benchmarks.view_table_stats import crossfit_best, naive_best

ROOT = Path(__file__).resolve().parents[2]
BANDS = ((0.0, 0.8), (0.8, 0.97), (0.97, 1.01))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=str(ROOT / "results/tables/oneview.jsonl"))
    ap.add_argument("--visibility", default=str(ROOT / "assets/scenes/ycb/visibility.json"))
    ap.add_argument("--edges", type=float, nargs="+", default=None, metavar="F",
                    help="band edges of the visible fraction, e.g. 0 0.3 0.5 0.7 0.85 1 (default 0 0.8 0.97 1)")
    a = ap.parse_args(argv)
    bands = BANDS if a.edges is None else tuple(zip(a.edges[:-1], [*a.edges[1:-1], a.edges[-1] + 0.01]))
    vis = json.loads(Path(a.visibility).read_text())["scenes"]
    tab = load_table(a.table)
    rows = []
    for r in tab.records:
        t, f = int(r["trial"]), vis[r["scene"]]["fraction"][int(r["target"])]
        y = tab.outcomes[t]
        rows.append((np.nan if f is None else f, tab.no_view[t].mean(), y.mean(), crossfit_best(y), naive_best(y)))
    x = np.array(rows)
    print(f"{tab.protocol} `{tab.method}`, {len(x)} trials\n")
    print("| target's visible fraction | trials | no view | random view | ceiling (cross-fitted) | naive ceiling |")
    print("|---|---|---|---|---|---|")
    for lo, hi in bands:
        m = (x[:, 0] >= lo) & (x[:, 0] < hi)
        if m.any():
            print(f"| {lo:.2f} - {min(hi, 1.0):.2f} | {m.sum()} | {x[m, 1].mean():.2f} | {x[m, 2].mean():.2f} | "
                  f"{x[m, 3].mean():.2f} | {x[m, 4].mean():.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
