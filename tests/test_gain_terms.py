"""experiments.gain_terms: the rank correlation and the report it prints (the decision terms themselves run on
the real map in ``python -m experiments.gain_terms``; the formula is tested in test_activegrasp_gain.py)."""
import numpy as np

from experiments.gain_terms import gain_terms as gt


def test_spearman_is_a_rank_correlation():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    assert gt.spearman(a, a ** 3) == 1.0 and gt.spearman(a, -a) == -1.0


def test_report_gives_medians_and_counts():
    rows = [{"episode": e, "grasp_share_best": s, "grasp_share_sum": s, "rho_lambda": 1.0, "rho_fisherrf": r,
             "same_best_as_lambda": True, "same_best_as_fisherrf": e == 0, "grad_on_target": 0.5,
             "lambda_share_means": 1e-6, "lambda_share_opacity_logits": 0.99, "rho_means_only": 0.1,
             "same_best_as_means_only": False, "means_only_grasp_share_best": 0.5}
            for e, (s, r) in enumerate([(0.0, 0.2), (0.1, 0.4), (0.2, 0.9)])]
    out = gt.format_report(rows)
    assert "3 decisions of 3 ActiveGrasp-YCB-v0 episodes" in out
    assert "best candidate's gain: 0.100 (0.000 to 0.200)" in out
    assert "FisherRF's score on the same map: 0.400 (0.200 to 0.900)" in out
    assert "as the lambda term's: 3/3; as FisherRF's: 1/3" in out
    assert "opacity_logits 0.990" in out and "same best candidate 0/3" in out
