"""The diagonal Fisher information is exact: compared with brute-force autograd, one backward per pixel/channel."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from activegrasp_env.types import CameraIntrinsics
from policies.perception.gaussian_map.cameras import Cameras
from policies.perception.gaussian_map.config import FisherConfig, RenderConfig
from policies.perception.gaussian_map.fisher import candidate_fisher, fisher_diagonal, information_gain, training_precision
from policies.perception.gaussian_map.gaussians import PARAM_NAMES, GaussianMap
from policies.perception.gaussian_map.synthetic import look_at, render_scene


def _scene(n: int, seed: int) -> GaussianMap:
    gen = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=gen, dtype=torch.float64)  # noqa: E731
    return GaussianMap(
        means=(r(n, 3) - 0.5) * 0.1,
        log_scales=torch.log(0.008 + 0.02 * r(n)),
        opacity_logits=(r(n) - 0.3) * 6,  # includes near-opaque Gaussians (alpha cap, termination)
        sh0=(r(n, 3) - 0.5) * 3,
        semantic_logits=(r(n) - 0.5) * 4,
    )


def _brute_force(g: GaussianMap, cams: Cameras, cfg: FisherConfig, rcfg: RenderConfig) -> list[dict]:
    from policies.perception.gaussian_map.backend import render

    g = GaussianMap(**{k: v.detach().clone().requires_grad_(True) for k, v in g.params().items()})
    out = render(g, cams, rcfg)
    params = [getattr(g, k) for k in PARAM_NAMES]
    chans = [(out.rgb[..., c], cfg.w_rgb) for c in range(3)] + [(out.depth, cfg.w_depth), (out.semantic, cfg.w_semantic)]
    res = []
    for v in range(len(cams)):
        acc = {k: torch.zeros_like(p) for k, p in zip(PARAM_NAMES, params)}
        for img, lam in chans:
            if lam == 0:
                continue
            flat = img[v].reshape(-1)
            for p in range(flat.numel()):
                if not flat[p].requires_grad:
                    continue
                grads = torch.autograd.grad(flat[p], params, retain_graph=True, allow_unused=True)
                for k, gr in zip(PARAM_NAMES, grads):
                    if gr is not None:
                        acc[k] += lam * gr**2
        res.append(acc)
    return res


def _rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-300))


@pytest.mark.parametrize("backend", ["torch", "numba"])
@pytest.mark.parametrize("seed", [0, 1])
def test_fisher_matches_brute_force_autograd(seed, backend):
    g = _scene(8, seed)
    k = CameraIntrinsics(12, 10, 14.0, 13.0, 6.2, 4.9)
    poses = [look_at(np.array([0.05, -0.3, 0.1]), np.zeros(3)), look_at(np.array([0.2, 0.2, 0.2]), np.array([0.01, 0, 0]))]
    cams = Cameras.from_poses(poses, k, torch.float64)
    cfg = FisherConfig(w_rgb=1.0, w_depth=2.0, w_semantic=0.5, all_params=True)
    rcfg = RenderConfig(backend="torch")  # the brute force differentiates the reference renderer
    fast = fisher_diagonal(g, cams, cfg, RenderConfig(backend=backend))
    slow = _brute_force(g, cams, cfg, rcfg)
    for v in range(len(poses)):
        for name in PARAM_NAMES:
            assert slow[v][name].abs().max() > 0, name
            assert _rel_err(fast[name][v], slow[v][name]) < 1e-5, (v, name)


def cap_stack_map() -> GaussianMap:
    """Six near-opaque Gaussians stacked on the optical axis: the 0.99 cap and early termination are active."""
    n = 6
    means = torch.tensor([[0.0, 0.0, 0.5 + 0.1 * i] for i in range(n)], dtype=torch.float64)
    means[:, :2] += torch.tensor([[0.0, 0.0], [0.0, 0.004], [-0.004, 0.0], [0.002, 0.002], [0, 0], [0.001, 0]],
                                 dtype=torch.float64)
    g = GaussianMap(
        means=means,
        log_scales=torch.log(torch.full((n,), 0.02, dtype=torch.float64)),
        opacity_logits=torch.tensor([8.0, 4.0, 6.0, 5.0, 1.0, 2.0], dtype=torch.float64),
        sh0=torch.randn(n, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64),
        semantic_logits=torch.linspace(-2, 2, n, dtype=torch.float64),
    )
    return g


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_fisher_exact_with_cap_and_termination(backend):
    # a stack of near-opaque Gaussians on the axis: the 0.99 cap and early termination are active
    g = cap_stack_map()
    n = g.means.shape[0]
    k = CameraIntrinsics(12, 10, 20.0, 20.0, 5.5, 4.5)  # the optical axis hits the centre of pixel (5, 4)
    cams = Cameras.from_poses(np.eye(4), k, torch.float64)
    from policies.perception.gaussian_map.render_torch import iter_pairs

    ref = RenderConfig(backend="torch")
    (_, _, pr), = list(iter_pairs(g, cams, ref))
    assert (pr.alpha_raw > 0.99).any()  # the cap is active somewhere
    centre = pr.pix == 4 * 12 + 5
    assert int(centre.sum()) < n  # early termination dropped Gaussians there
    cfg = FisherConfig(w_rgb=0.7, w_depth=3.0, w_semantic=1.0, all_params=True)
    fast = fisher_diagonal(g, cams, cfg, RenderConfig(backend=backend))
    slow = _brute_force(g, cams, cfg, ref)
    for name in PARAM_NAMES:
        assert _rel_err(fast[name][0], slow[0][name]) < 1e-5, name


def test_fisher_means_only_and_chunked_batched():
    g = _scene(30, 4).to(torch.float32)
    k = CameraIntrinsics(20, 16, 20.0, 20.0, 10.0, 8.0)
    poses = [look_at(np.array([0.3 * np.cos(a), 0.3 * np.sin(a), 0.2]), np.zeros(3)) for a in np.linspace(0, 6, 5)]
    cams = Cameras.from_poses(poses, k)
    means_only = FisherConfig(all_params=False)
    a = fisher_diagonal(g, cams, means_only, RenderConfig(backend="torch"))
    assert set(a) == {"means"} and a["means"].shape == (5, 30, 3)
    b = fisher_diagonal(g, cams, means_only, RenderConfig(backend="torch", max_pairs_per_chunk=300))
    torch.testing.assert_close(a["means"], b["means"], rtol=1e-4, atol=1e-3)
    one = fisher_diagonal(g, Cameras.from_poses(poses[2], k), means_only, RenderConfig(backend="torch"))
    torch.testing.assert_close(a["means"][2], one["means"][0], rtol=1e-4, atol=1e-3)
    c = fisher_diagonal(g, cams, means_only)  # the kernel
    assert set(c) == {"means"}
    torch.testing.assert_close(c["means"], a["means"], rtol=1e-4, atol=1e-3)


def test_training_precision_and_information_gain():
    k = CameraIntrinsics.from_fov(64, 48, 60.0)
    views = [render_scene(look_at(np.array([0.4, 0.0, 0.3]), np.array([0, 0, 0.03])), k)]
    from policies.perception.gaussian_map.gaussians import gaussians_from_view

    g = gaussians_from_view(views[0], stride=4)
    cfg = FisherConfig(all_params=True, candidate_width=24)
    hd = training_precision(g, views, cfg)
    assert (hd["means"] >= cfg.prior_precision).all()
    assert hd["visibility"].shape == (len(g),) and set(hd["constrained"].unique().tolist()) <= {0.0, 1.0}
    assert hd["constrained"].mean() > 0.5  # the Gaussians unprojected from the taken view are mostly seen in it
    cand = candidate_fisher(g, [views[0].pose, look_at(np.array([-0.4, 0.0, 0.3]), np.array([0, 0, 0.03]))], k, cfg)
    score = information_gain(cand, hd)
    assert score.shape == (2,)
    assert score[1] > score[0]  # the opposite side is more informative than the view already taken
    with pytest.raises(ValueError):
        training_precision(g, [], cfg)


def test_presets():
    rf, ag = FisherConfig.fisherrf(), FisherConfig.activegrasp()
    assert (rf.w_rgb, rf.w_depth, rf.w_semantic, rf.all_params, rf.prior_precision) == (1.0, 0.0, 0.0, True, 1e-6)
    assert (ag.w_rgb, ag.w_depth, ag.all_params, ag.prior_precision) == (1.0, 1.0, True, 1e-6)
    assert ag == FisherConfig()  # the defaults are the ActiveGrasp preset
    assert FisherConfig.fisherrf(candidate_width=32).candidate_width == 32


def test_unconstrained_gaussians_are_left_out_of_the_score():
    # an opaque wall in front of a small Gaussian: in the taken view (on the axis) the small one is early-terminated
    # everywhere, so no data constrains it; a candidate from the side sees it
    wall_xy = torch.stack(torch.meshgrid(torch.linspace(-0.04, 0.04, 9), torch.linspace(-0.04, 0.04, 9), indexing="ij"), -1)
    n_wall = wall_xy.shape[0] * wall_xy.shape[1]
    means = torch.cat([torch.cat([wall_xy.reshape(-1, 2), torch.full((n_wall, 1), 0.5)], 1), torch.tensor([[0.0, 0.0, 0.56]])])
    n = n_wall + 1
    g = GaussianMap(
        means=means.double(), log_scales=torch.full((n,), float(np.log(0.008)), dtype=torch.float64),
        opacity_logits=torch.full((n,), 8.0, dtype=torch.float64),
        sh0=torch.zeros(n, 3, dtype=torch.float64), semantic_logits=torch.zeros(n, dtype=torch.float64),
    )
    k = CameraIntrinsics(32, 32, 40.0, 40.0, 16.0, 16.0)
    taken = render_scene(np.eye(4), k)  # only its pose and intrinsics are used
    side = look_at(np.array([0.3, 0.0, 0.56]), np.array([0.0, 0.0, 0.56]))
    cfg = FisherConfig(candidate_width=32, precision_width=32)
    hd = training_precision(g, [taken], cfg)
    assert float(hd["visibility"][-1]) == 0.0 and float(hd["constrained"][-1]) == 0.0
    assert float(hd["constrained"][:-1].min()) == 1.0
    cand = candidate_fisher(g, [taken.pose, side], k, cfg)
    assert float(cand["means"][1, -1].abs().sum()) > 0  # the side view sees the hidden Gaussian
    s = information_gain(cand, hd)
    manual = sum((f / hd[name][None]).reshape(2, n, -1)[:, :-1].sum((1, 2))
                 for name, f in cand.items())
    torch.testing.assert_close(s, manual)
    s_prior = information_gain(cand, training_precision(g, [taken], FisherConfig(candidate_width=32, precision_width=32,
                                                                                 min_visibility=0.0)))
    assert float(s_prior[1]) > 10 * float(s[1])  # with only the prior, the hidden Gaussian dominates the side view
    # grasp weights: only the weighted Gaussians count
    w = torch.zeros(n, dtype=torch.float64)
    w[:5] = 1.0
    sw = information_gain(cand, hd, w)
    manual_w = sum((f / hd[name][None]).reshape(2, n, -1)[:, :5].sum((1, 2)) for name, f in cand.items())
    torch.testing.assert_close(sw, manual_w)


def test_grasp_weights_mark_the_foreground_points():
    from policies.perception.gaussian_map.fisher import grasp_weights
    from policies.perception.gaussian_map.points import GraspPoints

    g = _scene(10, 0)
    gp = GraspPoints(g.means[[1, 3, 3]], g.means[[0]], torch.tensor([1, 3, 3]), torch.tensor([0]), g.means[1])
    w = grasp_weights(g, gp)
    assert w.tolist() == [0, 1, 0, 1, 0, 0, 0, 0, 0, 0]
