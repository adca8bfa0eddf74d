"""The power figures of the benchmark's paired tests (benchmarks.stats), checked by hand, by brute force and
by simulation."""
import math

import numpy as np
import pytest

from benchmarks import stats


def test_critical_values_by_brute_force():
    for m in range(0, 160):
        expected = max((k for k in range(m // 2 + 1) if stats.mcnemar_exact(k, m - k) <= 0.05), default=-1)
        assert stats.mcnemar_critical(m) == expected, m
    assert stats.mcnemar_critical(5) == -1 and stats.mcnemar_critical(6) == 0  # 2/32 > 0.05 >= 2/64


def test_power_by_hand_and_by_simulation():
    # every trial discordant, every discordant trial one way: 6 pairs reject (p = 2/64), 5 never do (2/32)
    assert stats.mcnemar_power(6, 1.0, 1.0) == pytest.approx(1.0)
    assert stats.mcnemar_power(5, 1.0, 1.0) == 0.0
    assert math.isnan(stats.detectable_difference(5, 1.0))
    # no difference: the power is the exact test's size, at most alpha
    assert stats.mcnemar_power(200, 0.2, 0.0) <= 0.05
    # against a seeded simulation of the same model (20 000 draws: standard error 0.003)
    rng = np.random.default_rng(0)
    n, d, delta = 100, 0.2, 0.12
    discordant = rng.binomial(n, d, 20_000)
    better = rng.binomial(discordant, 0.5 * (1 + delta / d))
    simulated = np.mean([stats.mcnemar_exact(int(b), int(m - b)) <= 0.05 for b, m in zip(better, discordant)])
    assert stats.mcnemar_power(n, d, delta) == pytest.approx(simulated, abs=0.012)


def test_detectable_difference_and_trials_needed_agree():
    mdd = stats.detectable_difference(100, 0.2)
    assert 0.10 < mdd < 0.15
    assert stats.mcnemar_power(100, 0.2, mdd) >= 0.8 > stats.mcnemar_power(100, 0.2, mdd - 0.002)
    assert stats.detectable_difference(400, 0.2) < mdd  # more trials resolve less
    assert stats.detectable_difference(100, 0.3) > mdd  # more discordance needs more
    n = stats.trials_for_difference(0.05, 0.2)
    assert stats.mcnemar_power(n, 0.2, 0.05) >= 0.8
    assert 500 < n < 800
    assert stats.detectable_difference(n, 0.2) <= 0.05 + 1e-3


@pytest.mark.parametrize("call, match", [
    (lambda: stats.mcnemar_power(100, 1.5, 0.1), "discordance is a probability"),
    (lambda: stats.mcnemar_power(100, 0.1, 0.2), "at most the discordance"),
    (lambda: stats.trials_for_difference(0.3, 0.2), "delta <= discordance"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
