"""What a view-outcome table says: the ceiling of one-view selection, the floor, the no-view and random-view
success rates, the headroom, and the offline score of any selector's choices.

A table holds, for each trial of a protocol, the outcomes of R grasp seeds with no extra view and with each of
K candidate views taken from the state after the initial views. Here it is an array per trial:
``outcomes[c, r]`` (1 success, 0 not) for candidate row c and grasp seed r, plus the no-view row. Everything in
this module is plain arithmetic on those arrays; the simulator never runs here.

The ceiling is estimated by **cross-fitting**: the seeds are split into two halves; the candidate with the best
success rate on one half is scored on the other, and the two directions are averaged (candidates tied on the
choosing half share the choice equally). The naive "best candidate's observed rate" is biased upward by the
maximum of noisy estimates (a trial where every candidate has p = 0.5 shows a naive ceiling near 1 with few
seeds); the cross-fitted one is unbiased for the success rate of the candidate that a selector choosing on R / 2
seeds would pick, which is at most the true best candidate's (a conservative ceiling).
``tests/test_view_table.py`` checks both on synthetic tables where the truth is known.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np


def _halves(num_seeds: int) -> tuple[np.ndarray, np.ndarray]:
    if num_seeds < 2:
        raise ValueError(f"cross-fitting needs at least 2 grasp seeds per candidate, got {num_seeds}")
    idx = np.arange(num_seeds)
    half = num_seeds // 2
    return idx[:half], idx[half: 2 * half]  # an odd last seed is left out of the ceiling (kept everywhere else)


def _check(outcomes) -> np.ndarray:
    y = np.asarray(outcomes, dtype=np.float64)
    if y.ndim != 2 or y.shape[0] < 1:
        raise ValueError(f"a trial's outcomes are a (candidates, seeds) array, got shape {y.shape}")
    if not np.isin(y, (0.0, 1.0)).all():
        raise ValueError("outcomes are 1 (success) or 0 (any other outcome)")
    return y


def crossfit_best(outcomes) -> float:
    """The cross-fitted success rate of the best candidate of one trial (module docstring)."""
    y = _check(outcomes)
    a, b = _halves(y.shape[1])
    est = []
    for choose, score in ((a, b), (b, a)):
        m = y[:, choose].mean(axis=1)
        best = np.flatnonzero(m == m.max())
        est.append(float(y[np.ix_(best, score)].mean()))
    return 0.5 * (est[0] + est[1])


def crossfit_best_position(tables: Sequence) -> tuple[float, int]:
    """(cross-fitted SR, trials used) of the best *fixed* table position: the same row (the i-th of each trial's
    spread candidates, which the env orders from the top of the view cap down) for every trial, chosen on half
    of the seeds over all trials and scored on the other half, both ways. A population-level choice rests on
    every trial's grasps, so it is far less noisy than the per-trial choice of :func:`crossfit_best`; it is
    another lower bound on the ceiling (a per-trial best view is at least as good as any fixed one). Only the
    trials with the most common number of candidates are used (NaN, 0 if fewer than 2)."""
    ys = [_check(y) for y in tables]
    if not ys:
        return float("nan"), 0
    shapes = [y.shape for y in ys]
    common = max(set(shapes), key=shapes.count)
    Y = np.stack([y for y in ys if y.shape == common])
    if len(Y) < 2:
        return float("nan"), len(Y)
    a, b = _halves(common[1])
    est = []
    for choose, score in ((a, b), (b, a)):
        m = Y[:, :, choose].mean(axis=(0, 2))
        best = np.flatnonzero(m == m.max())
        est.append(float(Y[:, best][:, :, score].mean()))
    return 0.5 * (est[0] + est[1]), len(Y)


def crossfit_worst(outcomes) -> float:
    """The cross-fitted success rate of the worst candidate of one trial (the floor; as :func:`crossfit_best`)."""
    return 1.0 - crossfit_best(1.0 - _check(outcomes))


def naive_best(outcomes) -> float:
    """The best candidate's observed success rate (biased upward; for comparison only)."""
    return float(_check(outcomes).mean(axis=1).max())


def between_candidate_variance(outcomes) -> float:
    """An unbiased estimate of the variance of P(success | view) across the trial's candidates: the variance
    of the candidates' mean outcomes less the part the seeds alone put there (mean within-candidate variance / R)."""
    y = _check(outcomes)
    k, r = y.shape
    if k < 2 or r < 2:
        return float("nan")
    return float(y.mean(axis=1).var(ddof=1) - y.var(axis=1, ddof=1).mean() / r)


def seed_variance(outcomes) -> float:
    """The mean within-candidate variance of the outcome over grasp seeds (p(1 - p) averaged over candidates,
    unbiased): what the grasp sampler's seed alone moves."""
    y = _check(outcomes)
    return float(y.var(axis=1, ddof=1).mean()) if y.shape[1] >= 2 else float("nan")


@dataclass(frozen=True)
class TableSummary:
    """The figures of a view-outcome table over its trials (each a mean over trials)."""

    trials: int
    no_view_sr: float
    """SR with no extra view (the no-view row, over its seeds)."""
    random_view_sr: float
    """SR of a uniformly random table candidate (mean over candidates and seeds)."""
    ceiling_sr: float
    """Cross-fitted SR of each trial's best candidate (the honest ceiling of one-view selection)."""
    naive_ceiling_sr: float
    """The best candidate's observed SR (biased upward; shown to say how much)."""
    floor_sr: float
    """Cross-fitted SR of each trial's worst candidate."""
    view_spread: float
    """Mean over trials of the between-candidate variance of P(success | view)."""
    seed_spread: float
    """Mean over trials of the within-candidate (grasp-seed) variance."""
    fixed_position_sr: float = float("nan")
    """Cross-fitted SR of the best fixed table position (:func:`crossfit_best_position`)."""

    @property
    def headroom(self) -> float:
        """Ceiling minus no-view SR: what one well-chosen view can add."""
        return self.ceiling_sr - self.no_view_sr


def summarize(tables: Mapping[int, np.ndarray], no_view: Mapping[int, np.ndarray]) -> TableSummary:
    """Summarize a table: ``tables[trial]`` the (candidates, seeds) outcomes, ``no_view[trial]`` the (seeds,)
    outcomes without an extra view (trials missing from either are left out)."""
    trials = sorted(set(tables) & set(no_view))
    if not trials:
        raise ValueError("no trial has both candidate rows and a no-view row")
    ys = [_check(tables[t]) for t in trials]
    mean = lambda xs: float(np.nanmean(np.asarray(xs, dtype=np.float64)))  # noqa: E731
    return TableSummary(
        trials=len(trials),
        no_view_sr=mean([np.asarray(no_view[t], dtype=np.float64).mean() for t in trials]),
        random_view_sr=mean([y.mean() for y in ys]),
        ceiling_sr=mean([crossfit_best(y) for y in ys]),
        naive_ceiling_sr=mean([naive_best(y) for y in ys]),
        floor_sr=mean([crossfit_worst(y) for y in ys]),
        view_spread=mean([between_candidate_variance(y) for y in ys]),
        seed_spread=mean([seed_variance(y) for y in ys]),
        fixed_position_sr=crossfit_best_position(ys)[0],
    )


@dataclass(frozen=True)
class OfflineScore:
    """A selector scored on a table: its expected SR and its regret against the table's ceiling."""

    trials: int
    sr: float
    """Mean over trials of the chosen candidate's success rate over the seeds."""
    ceiling_sr: float
    regret: float
    """ceiling_sr - sr."""
    per_trial: dict
    """trial -> the chosen candidate's success rate."""


def offline_score(tables: Mapping[int, np.ndarray], candidates: Mapping[int, Sequence[int]],
                  choices: Mapping[int, int]) -> OfflineScore:
    """Score ``choices`` (trial -> chosen candidate index, as the env numbers candidates) on a table whose rows
    for trial t are the candidates ``candidates[t]`` in that order. A choice that is not one of the trial's table
    candidates is an error: give the selector only the table's candidates to choose from."""
    trials = sorted(choices)
    if not trials:
        raise ValueError("no choices to score")
    per_trial, ceil = {}, []
    for t in trials:
        if t not in tables:
            raise ValueError(f"trial {t} is not in the table (it has {len(tables)} trials)")
        row = list(candidates[t])
        c = int(choices[t])
        if c not in row:
            raise ValueError(f"trial {t}: candidate {c} is not one of the table's candidates {row}")
        y = _check(tables[t])
        per_trial[t] = float(y[row.index(c)].mean())
        ceil.append(crossfit_best(y))
    sr = float(np.mean(list(per_trial.values())))
    ceiling = float(np.mean(ceil))
    return OfflineScore(len(trials), sr, ceiling, ceiling - sr, per_trial)
