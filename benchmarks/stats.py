"""The statistics of the benchmark's tables: Wilson intervals, the exact McNemar test, ECE.

One home for them: the report, the leaderboard and the experiments all use these (a 95 % interval is always
``z = 1.959963984540054``, the normal quantile, not a rounded 1.96).
"""
from __future__ import annotations

import functools

import math
from typing import Sequence

import numpy as np

Z95 = 1.959963984540054
"""The two-sided 95 % normal quantile."""
ECE_BINS = 15
"""Equal-width bins of the expected calibration error."""


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of k successes in n trials ((nan, nan) for n = 0)."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value of b and c discordant pairs: 2 P(X <= min(b, c)), X ~ Bin(b + c, 1/2),
    capped at 1 (1 when there is no discordant pair)."""
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def expected_calibration_error(conf: Sequence[float], correct: Sequence[bool], bins: int = ECE_BINS) -> float:
    """ECE with ``bins`` equal-width bins (the grasp model's own :func:`~policies.grasping.ebm.calibration.ece`)."""
    from policies.grasping.ebm.calibration import ece

    return ece(np.asarray(conf, dtype=np.float64), np.asarray(correct, dtype=np.float64), bins)


# ------------------------------------------------------------------------------------------------------- power
ALPHA = 0.05
"""The significance level of the benchmark's paired tests."""
POWER = 0.8
"""The power at which the report quotes the smallest detectable difference."""


def mcnemar_critical(n_discordant: int, alpha: float = ALPHA) -> int:
    """The largest k with ``mcnemar_exact(k, n - k) <= alpha`` (-1 when no split of n discordant pairs is
    significant): the exact test rejects when the smaller of the two discordant counts is <= k."""
    return int(_critical_values(max(int(n_discordant), 0), alpha)[-1])


def mcnemar_power(n: int, discordance: float, delta: float, alpha: float = ALPHA) -> float:
    """The probability that the exact McNemar test on ``n`` paired trials rejects at level ``alpha`` when a
    trial is discordant with probability ``discordance`` and the two success rates differ by ``delta``.

    The model: the number of discordant trials D ~ Bin(n, discordance); each discordant trial favours the
    better method with probability q = (1 + delta / discordance) / 2, so E[b - c] / n = delta. The power sums
    P(D) P(reject | D) exactly over every D (no normal approximation)."""
    from scipy.stats import binom

    if not 0.0 <= discordance <= 1.0:
        raise ValueError(f"discordance is a probability in [0, 1]; got {discordance!r}")
    if not 0.0 <= abs(delta) <= discordance:
        raise ValueError(f"|delta| can be at most the discordance ({discordance}); got {delta!r}")
    if n <= 0 or discordance == 0.0:
        return 0.0
    q = 0.5 * (1.0 + abs(delta) / discordance)
    d = np.arange(n + 1)
    p_d = binom.pmf(d, n, discordance)
    k = _critical_values(n, alpha)
    # reject when b <= k or b >= m - k, b ~ Bin(m, q) the pairs where the better method alone succeeds
    reject = np.where(k >= 0, binom.cdf(k, d, q) + binom.sf(d - k - 1, d, q), 0.0)
    return float(np.sum(p_d * reject))


@functools.lru_cache(maxsize=256)
def _critical_values(n: int, alpha: float) -> np.ndarray:
    """``mcnemar_critical(m, alpha)`` for m = 0 .. n, vectorised: the binomial quantile, then one step either
    way so that 2 P(X <= k) <= alpha < 2 P(X <= k + 1) holds (in floating point, whose error is far below the
    gap between neighbouring tail probabilities). Cached (read-only): a report's power bisections ask for the
    same n thousands of times."""
    from scipy.stats import binom

    m = np.arange(n + 1)
    k = np.floor(binom.ppf(alpha / 2, m, 0.5)).astype(np.int64)
    ok = lambda kk: (kk >= 0) & (2.0 * binom.cdf(kk, m, 0.5) <= alpha) & (kk <= m // 2)  # noqa: E731
    for _ in range(3):
        k = np.where((k >= 0) & ~ok(k), k - 1, k)
        k = np.where(ok(k + 1), k + 1, k)
    out = np.where(ok(k), k, -1)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=4096)
def detectable_difference(n: int, discordance: float, alpha: float = ALPHA, power: float = POWER,
                          tol: float = 1e-4) -> float:
    """The smallest SR difference the exact McNemar test on ``n`` paired trials detects with probability
    ``power`` at level ``alpha``, when trials are discordant at rate ``discordance``; ``nan`` when even the
    largest possible difference (every discordant trial one way: delta = discordance) is not detected that
    often, or there is no discordance. Cached: a report asks for each pair's figure more than once."""
    if n <= 0 or discordance <= 0.0 or mcnemar_power(n, discordance, discordance, alpha) < power:
        return float("nan")
    lo, hi = 0.0, float(discordance)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if mcnemar_power(n, discordance, mid, alpha) >= power:
            hi = mid
        else:
            lo = mid
    return hi


def trials_for_difference(delta: float, discordance: float, alpha: float = ALPHA, power: float = POWER,
                          max_trials: int = 100_000) -> int:
    """The fewest paired trials whose exact McNemar test detects an SR difference ``delta`` with probability
    ``power`` at level ``alpha`` when trials are discordant at rate ``discordance`` (a bisection over n; the
    power of the exact test is nearly, not strictly, monotone in n, so this is the first n of the bisection's
    bracket, good to a trial or two)."""
    if not 0.0 < delta <= discordance <= 1.0:
        raise ValueError(f"need 0 < delta <= discordance <= 1; got delta={delta!r}, discordance={discordance!r}")
    lo, hi = 1, 16
    while mcnemar_power(hi, discordance, delta, alpha) < power:
        lo, hi = hi, hi * 2
        if hi > max_trials:
            raise ValueError(f"more than {max_trials} trials needed for delta={delta} at discordance {discordance}")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if mcnemar_power(mid, discordance, delta, alpha) >= power:
            hi = mid
        else:
            lo = mid
    return hi
