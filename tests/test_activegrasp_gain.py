"""The ActiveGrasp information gain I(x): the formula, and its preference for views of the region the grasp
model is uncertain about (a toy grasp model on a synthetic Gaussian map)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from activegrasp_env.types import CameraIntrinsics
from policies.grasping.ebm.model import twist_gradient
from policies.grasping.ebm.sampler import SamplerConfig
from policies.perception.gaussian_map.config import FisherConfig, PointsConfig
from policies.perception.gaussian_map.gaussians import PARAM_NAMES, gaussians_from_view
from policies.perception.gaussian_map.synthetic import TARGET, look_at, render_scene
from policies.views.grasp_information import GainConfig, activegrasp_scores, information_gain


def test_information_gain_formula():
    gen = torch.Generator().manual_seed(0)
    n, v, lam = 7, 3, 1e-4
    shapes = {"means": (n, 3), "log_scales": (n,), "opacity_logits": (n,), "sh0": (n, 3), "semantic_logits": (n,)}
    hd = {k: torch.rand(s, generator=gen, dtype=torch.float64) + 1e-3 for k, s in shapes.items()}
    hd["constrained"] = torch.tensor([1, 1, 0, 1, 1, 1, 0], dtype=torch.float64)
    hx = {k: torch.rand((v, *s), generator=gen, dtype=torch.float64) for k, s in shapes.items()}
    grad = torch.randn((n, 3), generator=gen, dtype=torch.float64)
    got = information_gain(hx, hd, grad, lam)
    want = torch.zeros(v, dtype=torch.float64)
    for x in range(v):
        for k in PARAM_NAMES:
            g2 = grad ** 2 if k == "means" else torch.zeros_like(hd[k])
            term = (g2 + lam) * (1 / hd[k] - 1 / (hd[k] + hx[k][x]))
            m = hd["constrained"][:, None] if term.ndim == 2 else hd["constrained"]
            want[x] += 0.5 * (term * m).sum()
    torch.testing.assert_close(got, want)
    # lambda alone (no gradient) still counts every parameter; a zero Fisher gives zero gain
    assert float(information_gain(hx, hd, torch.zeros_like(grad), lam).min()) > 0
    zero = {k: torch.zeros_like(t) for k, t in hx.items()}
    assert float(information_gain(zero, hd, grad, lam).abs().max()) == 0.0
    # the lambda term on the means only: the other parameters drop out (their grad_eta is zero)
    m = hd["constrained"][:, None]
    want_means = torch.stack([0.5 * ((grad ** 2 + lam) * (1 / hd["means"] - 1 / (hd["means"] + hx["means"][x])) * m).sum()
                              for x in range(v)])
    torch.testing.assert_close(information_gain(hx, hd, grad, lam, ("means",)), want_means)
    assert float(information_gain(hx, hd, torch.zeros_like(grad), lam, ("means",)).min()) > 0


def test_lambda_parameters_are_checked():
    assert GainConfig(lambda_parameters=("means", "sh0")).lambda_parameters == ("means", "sh0")
    with pytest.raises(ValueError, match="did you mean 'opacity_logits'"):
        GainConfig(lambda_parameters=("opacity_logit",))
    for bad in ((), "means"):
        with pytest.raises(ValueError, match="non-empty tuple"):
            GainConfig(lambda_parameters=bad)


class ToyGraspModel(nn.Module):
    """p_S depends on the height of the target's points on one side of x = 0 only (and on the grasp's distance to
    the target): the model is uncertain about that side and indifferent to the other."""

    def __init__(self, side: float):
        super().__init__()
        self.side = side

    def encode(self, points):
        return {"points": points}

    def log_probs(self, scene, T, width, sigma):
        pts = scene["points"]
        sel = ((pts[..., 3] > 0.5) & (self.side * pts[..., 0] > 0)).to(pts.dtype)
        z = (pts[..., 2] * sel).sum(-1) / sel.sum(-1).clamp(min=1)
        centre = (pts[..., :3] * (pts[..., 3:] > 0.5)).sum(1) / (pts[..., 3:] > 0.5).sum(1)
        d2 = ((T[..., :3, 3] - centre.detach()[:, None]) ** 2).sum(-1)
        logit = 60.0 * (z[:, None] - 0.05) - 1.0 - 50.0 * d2
        return nn.functional.logsigmoid(logit), nn.functional.logsigmoid(-logit)

    def energy_and_grad(self, scene, T, width, sigma, which=0, translation_scale=0.1, create_graph=False):
        return twist_gradient(lambda Tp: -self.log_probs(scene, Tp, width, sigma)[which], T, translation_scale, create_graph)


def _mirror_map():
    """A hand-made Gaussian map exactly symmetric under x -> -x: a target bar (x in [-0.1, 0.1], 3 cm up) on a
    table patch, seen once from far above; Gaussian i and i + n are mirror twins."""
    from policies.perception.gaussian_map.gaussians import GaussianMap

    xs = torch.arange(0.0025, 0.1, 0.005, dtype=torch.float64)
    ys = torch.arange(-0.01, 0.0101, 0.005, dtype=torch.float64)
    bar = torch.stack(torch.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    bar = torch.cat([bar, torch.full((len(bar), 1), 0.03, dtype=torch.float64)], 1)
    tx = torch.arange(0.005, 0.16, 0.01, dtype=torch.float64)
    ty = torch.arange(-0.08, 0.0801, 0.01, dtype=torch.float64)
    table = torch.stack(torch.meshgrid(tx, ty, indexing="ij"), -1).reshape(-1, 2)
    table = torch.cat([table, torch.zeros((len(table), 1), dtype=torch.float64)], 1)
    means = torch.cat([bar, table])
    m = len(means)
    sem = torch.cat([torch.full((len(bar),), 3.0), torch.full((len(table),), -3.0)]).double()
    gen = torch.Generator().manual_seed(0)
    half = GaussianMap(means=means, log_scales=torch.full((m,), float(np.log(0.004)), dtype=torch.float64),
                       opacity_logits=torch.full((m,), 2.0, dtype=torch.float64),
                       sh0=torch.rand((m, 3), generator=gen, dtype=torch.float64) - 0.5, semantic_logits=sem)
    mirrored = GaussianMap(**{**half.params(), "means": means * torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)})
    k = CameraIntrinsics.from_fov(64, 48, 60.0)
    top = render_scene(look_at(np.array([0.0, 0.001, 0.6]), np.array([0.0, 0.0, 0.0])), k)  # only pose + intrinsics used
    return GaussianMap.concat(half, mirrored), top, k


def _swap(d: dict, n: int) -> dict:
    perm = torch.cat([torch.arange(n, 2 * n), torch.arange(n)])
    return {name: t[..., perm, :] if t.ndim >= 2 and t.shape[-2] == 2 * n and t.shape[-1] == 3 else t[..., perm]
            for name, t in d.items()}


def test_prefers_the_view_of_the_side_the_grasp_model_is_uncertain_about():
    """Two candidates see mirror-image, equally unseen halves of a symmetric map (their Fishers are exact mirror
    images, H_D symmetric); the toy grasp model's p_S depends on one half only. At the default lambda the gain
    prefers the candidate that sees the uncertain half, and the preference flips with the model."""
    from policies.perception.gaussian_map.fisher import candidate_fisher, training_precision
    from policies.views.grasp_information import entropy_gradient

    gmap, top, k = _mirror_map()
    n = len(gmap) // 2
    cfg = GainConfig(fisher=FisherConfig.activegrasp(candidate_width=32, precision_width=64),
                     points=PointsConfig(num_points=128), sampler=SamplerConfig(num_grasps=64, levels=4, refine_steps=1))
    fa = candidate_fisher(gmap, [look_at(np.array([-0.1, -0.15, 0.15]), np.array([-0.1, 0.0, 0.03]))], k, cfg.fisher)
    fb = _swap(fa, n)  # the mirror candidate's Fisher: its twin Gaussians see exactly what the first one's saw
    hd = training_precision(gmap, [top], cfg.fisher)
    hd = {name: (t + _swap({name: t}, n)[name]) / 2 for name, t in hd.items()}  # exactly symmetric
    cand = {name: torch.cat([fa[name], fb[name]]) for name in fa}
    for side, better in ((-1.0, 0), (1.0, 1)):
        grad, info = entropy_gradient(ToyGraspModel(side), gmap, cfg)
        assert 0.05 < info["mean_p_success"] < 0.95 and info["eta"] > 0.1
        on_side = (side * gmap.means[:, 0] > 0)
        assert float((grad[~on_side] ** 2).sum()) == 0.0 and float((grad[on_side] ** 2).sum()) > 0
        s = information_gain(cand, hd, grad, cfg.hessian_lambda)
        assert s[better] > s[1 - better], (side, s)
        g_only = information_gain(cand, hd, grad, 0.0)
        assert g_only[better] > 1.2 * g_only[1 - better], (side, g_only)


def test_scores_on_a_synthetic_map_are_finite_with_timings():
    gmap, top, k = _mirror_map()
    cfg = GainConfig(fisher=FisherConfig.activegrasp(candidate_width=32, precision_width=64),
                     points=PointsConfig(num_points=128), sampler=SamplerConfig(num_grasps=64, levels=4, refine_steps=1))
    poses = np.stack([look_at(np.array([x, -0.15, 0.15]), np.array([x, 0.0, 0.03])) for x in (-0.1, 0.1, 0.0)])
    if True:
        s, info = activegrasp_scores(ToyGraspModel(1.0), gmap, [top], poses, k, cfg)
    assert s.shape == (3,) and np.isfinite(s).all() and (s > 0).all()
    assert {"grasp_sampling", "grad_eta", "fisher", "gain", "eta"} <= set(info)


def test_the_reference_form_is_what_the_authors_ran():
    from policies.views.grasp_information import GainConfig

    ref = GainConfig.reference()
    assert ref.hessian_lambda == 0.0 and ref.gradient_square == "split" and ref.energy_scale == 2.0
    assert not ref.fisher.all_params and ref.fisher.prior_precision == 1e-4 and ref.fisher.min_visibility == 0.0
    assert ref.fisher.w_rgb == 1.0 and ref.fisher.w_depth == 1.0
    default = GainConfig()  # the printed Eq. 9, as the recorded activegrasp rows ran it
    assert default.hessian_lambda == 1e-4 and default.gradient_square == "squared" and default.energy_scale == 1.0
    with pytest.raises(ValueError, match=r"gradient_square must be one of \['squared', 'split'\], got 'splt' \(did you mean 'split'\?\)"):
        GainConfig(gradient_square="splt")
    with pytest.raises(ValueError, match="energy_scale must be a number > 0"):
        GainConfig(energy_scale=0)
    with pytest.raises(ValueError, match="gradient_folds must be an integer >= 2, got 1"):
        GainConfig(gradient_folds=1)
