"""How conservative the cross-fitted ceiling of a view-outcome table is, by the number of grasp seeds (issue 31).

    python -m experiments.ceiling_estimator [--table results/tables/occluded.jsonl] [--reps 400]

The table's ceiling (``benchmarks.view_table_stats.crossfit_best``) chooses each trial's best candidate on half of
the grasp seeds and scores it on the other half: unbiased for that choice, so never above the true best view's
success probability. With R = 2 the choice rests on one grasp per candidate, and the estimate sits between a
random view and the truth. How far below? The truth is unknown on the real table, so this study fits a simple
model to it and simulates: per trial, candidate probabilities ``p_c ~ Beta(m_t k, (1 - m_t) k)`` around the
trial's observed rate shrunk by a pseudo-count ``a`` (``m_t = (successes + a) / (grasps + 2a)``), with ``a`` and
one concentration ``k`` fitted (grid search) so that simulated tables at the real K and R reproduce the real
table's random-view SR, cross-fitted and naive ceilings and between-view variance. Then, for R = 2 .. 8 seeds, it prints the model's true
ceiling (mean over trials of max_c p_c), the cross-fitted and the naive estimates, and what a trial costs in
grasps. Model-dependent by construction: it says how much of the gap between the cross-fitted and the naive
ceiling a larger R would close, not what the real ceiling is. No simulator; seconds.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.view_table import load_table
from benchmarks.view_table_stats import between_candidate_variance, crossfit_best, naive_best

ROOT = Path(__file__).resolve().parents[2]


def simulate(means: np.ndarray, k: float, candidates: int, seeds: int, reps: int, rng) -> dict[str, float]:
    """Mean over reps x trials of the true ceiling and the estimators on simulated tables."""
    out = {"truth": [], "crossfit": [], "naive": [], "random": [], "view_var": []}
    for _ in range(reps):
        p = rng.beta(means[:, None] * k, (1 - means[:, None]) * k, size=(len(means), candidates))
        y = (rng.random((len(means), candidates, seeds)) < p[..., None]).astype(np.float64)
        out["truth"].append(p.max(axis=1).mean())
        out["random"].append(p.mean())
        out["crossfit"].append(np.mean([crossfit_best(t) for t in y]))
        out["naive"].append(np.mean([naive_best(t) for t in y]))
        out["view_var"].append(np.mean([between_candidate_variance(t) for t in y]))
    return {key: float(np.mean(v)) for key, v in out.items()}


KEYS = ("random", "crossfit", "naive", "view_var")
SCALE = {"random": 1.0, "crossfit": 1.0, "naive": 1.0, "view_var": 10.0}  # the variance is ~10x smaller


def trial_means(ys: list[np.ndarray], a: float) -> np.ndarray:
    return np.array([(y.sum() + a) / (y.size + 2.0 * a) for y in ys])


def fit(ys, real, candidates, seeds, rng, reps=40) -> tuple[float, float, dict]:
    """(a, k, simulated figures) minimising the squared misfit of :data:`KEYS` (grid over a and log k)."""
    best = None
    for a in (0.02, 0.05, 0.1, 0.2, 0.5, 1.0):
        means = trial_means(ys, a)
        for k in np.exp(np.linspace(np.log(0.2), np.log(300.0), 16)):
            s = simulate(means, float(k), candidates, seeds, reps, rng)
            loss = sum((SCALE[q] * (s[q] - real[q])) ** 2 for q in KEYS)
            if best is None or loss < best[0]:
                best = (loss, a, float(k), s)
    return best[1], best[2], best[3]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default=str(ROOT / "results/tables/occluded.jsonl"))
    ap.add_argument("--reps", type=int, default=400, help="simulated copies of the table per R (default 400)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    tab = load_table(a.table)
    ys = [tab.outcomes[t] for t in sorted(tab.outcomes)]
    K, R = ys[0].shape
    real = {"crossfit": np.mean([crossfit_best(y) for y in ys]), "naive": np.mean([naive_best(y) for y in ys]),
            "random": np.mean([y.mean() for y in ys]), "view_var": np.mean([between_candidate_variance(y) for y in ys])}
    a_fit, k, sim = fit(ys, real, K, R, rng)
    means = trial_means(ys, a_fit)
    print(f"{tab.protocol} `{tab.method}`: {len(ys)} trials, K = {K}, R = {R}; fitted pseudo-count a = {a_fit:g}, "
          f"concentration k = {k:.2f}\n")
    print("| figure at the real K, R | real table | fitted model |\n|---|---|---|")
    for q in KEYS:
        print(f"| {q} | {real[q]:.4f} | {sim[q]:.4f} |")
    print()
    print("| seeds R | grasps per trial (K + 1) R | model's true ceiling | cross-fitted | naive | random view | "
          "cross-fitted - truth |")
    print("|---|---|---|---|---|---|---|")
    for r in (2, 4, 6, 8):
        s = simulate(means, k, K, r, a.reps, rng)
        print(f"| {r} | {(K + 1) * r} | {s['truth']:.3f} | {s['crossfit']:.3f} | {s['naive']:.3f} | {s['random']:.3f} | "
              f"{100 * (s['crossfit'] - s['truth']):+.1f} pts |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
