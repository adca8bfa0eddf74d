"""Post-hoc calibrators of p_S (policies.grasping.ebm.calibrators): they recover a known miscalibration, isotonic
agrees with scikit-learn's fit, bad input is refused, and a checkpoint's calibrator changes the reported p_S of
the real policy but not its ranked grasps."""
from __future__ import annotations

import numpy as np
import pytest

from policies.grasping.ebm.calibrators import EPS, Calibrator, cross_validated, fit_isotonic, fit_platt


def _overconfident(n: int, seed: int):
    """True p ~ U(0.05, 0.95); the reported p is sharpened: logit(r) = 2.5 logit(t) + 0.8."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.05, 0.95, n)
    r = 1 / (1 + np.exp(-(2.5 * np.log(t / (1 - t)) + 0.8)))
    return r, (rng.random(n) < t).astype(float)


def test_platt_recovers_a_known_miscalibration_and_both_lower_the_held_out_ece():
    r, y = _overconfident(4000, seed=0)
    cal = fit_platt(r, y)
    a, b = cal.params
    assert a == pytest.approx(0.4, abs=0.06) and b == pytest.approx(-0.32, abs=0.12)  # the inverse map
    cv = cross_validated(r, y, folds=5, seed=0)
    assert cv["none"]["ece"] > 0.1
    for kind in ("platt", "isotonic"):
        assert cv[kind]["ece"] < 0.04 and cv[kind]["nll"] < cv["none"]["nll"] and cv[kind]["brier"] < cv["none"]["brier"]


def test_isotonic_is_monotone_bounded_and_matches_scikit_learn():
    from sklearn.isotonic import IsotonicRegression

    r, y = _overconfident(600, seed=1)
    cal = fit_isotonic(r, y)
    grid = np.linspace(0, 1, 201)
    out = cal(grid)
    assert (np.diff(out) >= 0).all() and out.min() >= EPS and out.max() <= 1 - EPS
    n = len(cal.params) // 2
    ours = np.unique(np.round(cal.params[n + 1: 2 * n - 1], 12))
    theirs = np.unique(np.round(IsotonicRegression().fit(r, y).predict(r), 12))
    assert np.array_equal(ours, theirs)


def test_round_trip_and_bad_input():
    cal = fit_platt([0.2, 0.8, 0.9, 0.1], [0, 1, 1, 1])
    assert Calibrator.from_dict(cal.to_dict()) == cal
    assert np.isnan(cal(np.array([np.nan, 0.5]))[0])
    with pytest.raises(ValueError, match="kind must be one of"):
        Calibrator("beta", (1.0, 0.0))
    with pytest.raises(ValueError, match="2 parameters"):
        Calibrator("platt", (1.0,))
    with pytest.raises(ValueError, match="non-decreasing"):
        Calibrator("isotonic", (0.0, 1.0, 0.9, 0.1))
    with pytest.raises(ValueError, match="outcomes must be 0 or 1"):
        fit_platt([0.5, 0.5], [0, 2])
    with pytest.raises(ValueError, match="as many outcomes"):
        fit_isotonic([0.5], [0, 1])
    with pytest.raises(ValueError, match="'kind', 'params'"):
        Calibrator.from_dict({"kind": "platt"})


def test_the_torch_map_is_the_numpy_map_and_its_gradient_is_the_slope():
    import torch

    p = np.r_[0.0, 1e-4, np.linspace(0.01, 0.99, 97), 1 - 1e-4, 1.0]
    for cal in (Calibrator("platt", (1.38, -1.62)), fit_isotonic(*_overconfident(400, 3))):
        t = torch.tensor(p, dtype=torch.float64, requires_grad=True)
        out = cal.torch(t)
        np.testing.assert_allclose(out.detach().numpy(), cal(p), rtol=1e-12, atol=1e-15)
        (g,) = torch.autograd.grad(out.sum(), t)
        inner = (p > 0.02) & (p < 0.98)
        h = 1e-6
        fd = (cal(p + h) - cal(p - h)) / (2 * h)
        n = len(cal.params) // 2
        knots = np.asarray(cal.params[:n]) if cal.kind == "isotonic" else np.zeros(0)
        smooth = inner & np.all(np.abs(p[:, None] - knots[None]) > 2 * h, axis=1)  # not on a kink
        np.testing.assert_allclose(g.numpy()[smooth], fd[smooth], rtol=1e-5, atol=1e-8)


def test_a_checkpoints_calibrator_changes_the_reported_p_not_the_grasps(tmp_path):
    import torch

    from policies.grasping.ebm.policy import DEFAULT_CHECKPOINT, EBMGraspPolicy
    from policies.grasping.ebm.sampler import SamplerConfig

    state = torch.load(DEFAULT_CHECKPOINT, map_location="cpu", weights_only=True)
    cal = Calibrator("platt", (0.5, -0.3), 100)
    state["meta"] = {**state.get("meta", {}), "calibrator": cal.to_dict()}
    path = tmp_path / "cal.pt"
    torch.save(state, path)
    rng = np.random.default_rng(0)
    pts = np.concatenate([np.c_[rng.normal([0.5, 0.0, 0.05], 0.02, (512, 3)), np.ones(512)],
                          np.c_[rng.uniform([0.35, -0.15, 0.0], [0.65, 0.15, 0.0], (512, 3)), np.zeros(512)]])
    sampler = SamplerConfig(num_grasps=32, levels=4)
    rows0, p0 = EBMGraspPolicy(DEFAULT_CHECKPOINT, sampler=sampler).from_points(pts, 8, seed=1)
    rows1, p1 = EBMGraspPolicy(path, sampler=sampler).from_points(pts, 8, seed=1)
    ok = np.isfinite(p0)
    assert ok.any() and np.array_equal(rows0, rows1, equal_nan=True)
    np.testing.assert_allclose(p1[ok], cal(p0[ok]), rtol=1e-12)
    state["meta"]["calibrator"] = {"kind": "platt", "params": [1.0]}
    torch.save(state, path)
    with pytest.raises(ValueError, match="is not a calibrator"):
        EBMGraspPolicy(path)


def test_the_shipped_calibrated_v2_is_v2_with_its_p_mapped():
    """``ebm_v2cal.pt`` (policy ``ebm-v2cal-centred``) holds ``ebm_v2.pt``'s weights and energy temperature and a Platt
    map fitted on executed grasps: the same ranked grasps as ``ebm-v2-centred``, p_S through the map."""
    import torch

    from policies.grasping.ebm.sampler import SamplerConfig
    from policies.grasping.registry import MODELS_DIR, make_grasp_policy

    v2 = torch.load(MODELS_DIR / "ebm_v2.pt", map_location="cpu", weights_only=True)
    cal_state = torch.load(MODELS_DIR / "ebm_v2cal.pt", map_location="cpu", weights_only=True)
    assert v2["model"].keys() == cal_state["model"].keys()
    assert all(torch.equal(v2["model"][k], cal_state["model"][k]) for k in v2["model"])
    assert cal_state["meta"]["temperature"] == v2["meta"]["temperature"]
    cal = Calibrator.from_dict(cal_state["meta"]["calibrator"])
    assert cal.kind == "platt" and cal.fitted_on >= 100
    rng = np.random.default_rng(0)
    pts = np.concatenate([np.c_[rng.normal([0.5, 0.0, 0.05], 0.02, (512, 3)), np.ones(512)],
                          np.c_[rng.uniform([0.35, -0.15, 0.0], [0.65, 0.15, 0.0], (512, 3)), np.zeros(512)]])
    sampler = SamplerConfig(num_grasps=32, levels=4)
    rows0, p0 = make_grasp_policy("ebm-v2-centred", sampler=sampler).from_points(pts, 8, seed=1)
    rows1, p1 = make_grasp_policy("ebm-v2cal-centred", sampler=sampler).from_points(pts, 8, seed=1)
    ok = np.isfinite(p0)
    assert ok.any() and np.array_equal(rows0, rows1, equal_nan=True)
    np.testing.assert_allclose(p1[ok], cal(p0[ok]), rtol=1e-12)
