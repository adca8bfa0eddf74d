"""The statistics of the benchmark's tables: Wilson intervals, the exact McNemar test, ECE.

One home for them: the report, the leaderboard and the experiments all use these (a 95 % interval is always
``z = 1.959963984540054``, the normal quantile, not a rounded 1.96).
"""
from __future__ import annotations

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
