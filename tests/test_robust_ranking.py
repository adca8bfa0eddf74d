"""Ranking grasps by p_S under pose errors (policies/grasping/robust.py)."""
import math

import numpy as np
import pytest
import torch

from policies.grasping.robust import RobustConfig, perturbed, robust_scores


def _poses(xs):
    T = torch.eye(4, dtype=torch.float64).repeat(len(xs), 1, 1)
    T[:, 0, 3] = torch.as_tensor(xs, dtype=torch.float64)
    return T


def test_perturbed_poses_keep_the_grasp_and_spread_as_configured():
    cfg = RobustConfig(perturbations=5, translation=0.004, rotation_deg=3.0)
    T = _poses(np.linspace(0, 0.1, 2000))
    P = perturbed(T, cfg, torch.Generator().manual_seed(0))
    assert P.shape == (2000, 5, 4, 4) and torch.equal(P[:, 0], T)
    R = P[:, 1:, :3, :3]
    assert torch.allclose(R.transpose(-1, -2) @ R, torch.eye(3, dtype=R.dtype).expand_as(R), atol=1e-10)
    d = (P[:, 1:, :3, 3] - T[:, None, :3, 3]).reshape(-1, 3)
    # 8000 draws per axis: the sample std is within 3 % of sigma (its standard error is sigma / sqrt(2 n) = 0.8 %)
    assert np.allclose(d.std(0).numpy(), 0.004, rtol=0.03), d.std(0)
    angle = torch.arccos(((R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)).reshape(-1)
    # the angle of a 3-D isotropic normal rotation vector is Maxwell-distributed: mean 2 sigma sqrt(2 / pi)
    assert float(angle.mean()) == pytest.approx(2 * math.radians(3.0) * math.sqrt(2 / math.pi), rel=0.03)
    again = perturbed(T, cfg, torch.Generator().manual_seed(0))
    assert torch.equal(P, again)


def test_robust_scores_prefer_the_wide_basin_over_the_narrow_peak():
    """Two grasps with the same p_S at their own pose: one on a 2 mm wide peak, one on a 5 cm wide plateau. Under
    5 mm of position error the plateau keeps its p_S and the peak loses most of it; the naive score ties them."""
    def p_of(P):
        x = P[:, 0, 3]
        narrow = 0.9 * torch.exp(-((x - 0.0) / 0.002) ** 2)
        wide = 0.9 * torch.exp(-((x - 0.2) / 0.05) ** 2)
        return torch.where(x < 0.1, narrow, wide)

    T = _poses([0.0, 0.2])
    assert torch.allclose(p_of(T), torch.tensor([0.9, 0.9], dtype=torch.float64))
    cfg = RobustConfig(perturbations=64, translation=0.005, rotation_deg=0.0)
    r = robust_scores(p_of, T, cfg, torch.Generator().manual_seed(1))
    assert r[1] > 0.85 and r[0] < 0.4, r
    m = robust_scores(p_of, T, RobustConfig(perturbations=64, statistic="min"), torch.Generator().manual_seed(1))
    assert m[1] > m[0] and float(m[0]) < 0.05


def test_the_policy_reorders_only_its_best_grasps_and_keeps_their_p_s():
    from activegrasp_env.point_sets import model_input_points
    from policies.grasping.ebm.model import GraspEnergyModel
    from policies.grasping.ebm.network import NetworkConfig
    from policies.grasping.ebm.policy import EBMGraspPolicy
    from policies.grasping.ebm.sampler import SamplerConfig

    torch.manual_seed(0)
    model = GraspEnergyModel(NetworkConfig(channels=8, knn=8, hidden=32, noise_features=8)).eval()
    rng = np.random.default_rng(0)
    pts = model_input_points(rng.normal(size=(300, 3)) * 0.02 + [0.5, 0.0, 0.05],
                             np.c_[rng.uniform(0.35, 0.65, size=(600, 2)), np.zeros(600)])
    sampler = SamplerConfig(num_grasps=64, levels=3, steps_per_level=1, refine_steps=1)
    plain = EBMGraspPolicy(model, sampler)
    robust = EBMGraspPolicy(model, sampler, robust=RobustConfig(top=16, translation=0.02, rotation_deg=30.0))  # an untrained net is smooth: large errors
    rows, p = plain.from_points(pts, 64, seed=3)
    rrows, rp = robust.from_points(pts, 16, seed=3)
    # the same samples (the draws come after the Langevin chains), the robust order among the plain best 16
    best = {tuple(np.round(r, 9)) for r in rows[:16]}
    assert {tuple(np.round(r, 9)) for r in rrows} == best
    by_row = {tuple(np.round(r, 9)): q for r, q in zip(rows, p)}
    assert np.allclose([by_row[tuple(np.round(r, 9))] for r in rrows], rp)  # p_S stays the model's at the pose
    assert not np.allclose(rrows, rows[:16])  # and it did reorder them
    r2, _ = robust.from_points(pts, 16, seed=3)
    assert np.array_equal(r2, rrows)


@pytest.mark.parametrize("bad, match", [
    (dict(perturbations=1), "perturbations"), (dict(perturbations=True), "perturbations"), (dict(top=0), "top"),
    (dict(translation=-0.1), "translation"), (dict(rotation_deg=float("nan")), "rotation_deg"),
    (dict(statistic="median"), "statistic"),
])
def test_bad_robust_configs_are_clear_errors(bad, match):
    with pytest.raises(ValueError, match=match):
        RobustConfig(**bad)


def test_the_policy_refuses_a_robust_option_of_the_wrong_type():
    from policies.grasping.ebm.model import GraspEnergyModel
    from policies.grasping.ebm.network import NetworkConfig
    from policies.grasping.ebm.policy import EBMGraspPolicy

    with pytest.raises(TypeError, match="robust must be"):
        EBMGraspPolicy(GraspEnergyModel(NetworkConfig(channels=8, knn=8, hidden=32, noise_features=8)), robust="yes")
