"""The compiled (numba) kernels against the pure-PyTorch reference: images, gradients and Fisher, with the alpha
cap and early termination active; float64 to ~1e-10, float32 to float32 precision; thread-count independence."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from activegrasp_env.types import CameraIntrinsics
from policies.perception.gaussian_map import raster_numba
from policies.perception.gaussian_map.backend import render
from policies.perception.gaussian_map.cameras import Cameras
from policies.perception.gaussian_map.config import FisherConfig, MapConfig, RenderConfig, TrainConfig
from policies.perception.gaussian_map.fisher import fisher_diagonal
from policies.perception.gaussian_map.gaussians import PARAM_NAMES, GaussianMap
from policies.perception.gaussian_map.render_torch import iter_pairs
from policies.perception.gaussian_map.synthetic import look_at, orbit_poses, render_scene
from policies.perception.gaussian_map.train import GaussianMapper
from test_gsmap_fisher import cap_stack_map

REF = RenderConfig(backend="torch")
KER = RenderConfig(backend="numba")


def _map(n: int, seed: int, dtype=torch.float64) -> GaussianMap:
    """Random clutter: small and large Gaussians, many near-opaque (the cap and early termination are active)."""
    gen = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=gen, dtype=torch.float64)  # noqa: E731
    big = r(n) < 0.3
    g = GaussianMap(
        means=(r(n, 3) - 0.5) * torch.tensor([0.12, 0.12, 0.08], dtype=torch.float64),
        log_scales=torch.where(big, torch.log(0.008 + 0.01 * r(n)), torch.log(0.001 + 0.004 * r(n))),
        opacity_logits=torch.where(r(n) < 0.4, 6.0 + 3 * r(n), (r(n) - 0.3) * 6),
        sh0=(r(n, 3) - 0.5) * 3,
        semantic_logits=(r(n) - 0.5) * 4,
    )
    return g.to(dtype)


def _cams(dtype, width=40, height=30, n=3):
    k = CameraIntrinsics(width, height, 1.1 * width, 1.1 * width, 0.51 * width, 0.49 * height)
    poses = [look_at(np.array([0.35 * np.cos(a), 0.35 * np.sin(a), 0.25]), np.array([0.0, 0.0, 0.0]))
             for a in np.linspace(0.3, 5.0, n)]
    return Cameras.from_poses(poses, k, dtype)


def _assert_cap_and_termination_active(g, cams):
    pairs = [pr for _, _, pr in iter_pairs(g, cams, REF)]
    assert any(bool((pr.alpha_raw > REF.alpha_max).any()) for pr in pairs), "alpha cap never active"
    a = render(g, cams, REF).alpha
    b = render(g, cams, dataclasses.replace(REF, transmittance_min=0.0)).alpha
    assert int((a != b).sum()) > 20, "early termination never active"


def _loss_and_grads(g: GaussianMap, cams: Cameras, cfg: RenderConfig, seed: int = 0):
    g = GaussianMap(**{k: v.detach().clone().requires_grad_(True) for k, v in g.params().items()})
    out = render(g, cams, cfg)
    gen = torch.Generator().manual_seed(seed)
    imgs = (out.rgb, out.depth, out.semantic, out.alpha)
    ws = [torch.randn(x.shape, generator=gen, dtype=torch.float64).to(x.dtype) for x in imgs]
    sum((x * w).sum() for x, w in zip(imgs, ws)).backward()
    return out, {k: getattr(g, k).grad for k in PARAM_NAMES}


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.detach().double(), b.detach().double()
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-300))


@pytest.mark.parametrize("seed", [0, 1])
def test_kernel_matches_reference_float64(seed):
    g = _map(400, seed)
    cams = _cams(torch.float64)
    _assert_cap_and_termination_active(g, cams)
    ref, g_ref = _loss_and_grads(g, cams, REF)
    ker, g_ker = _loss_and_grads(g, cams, KER)
    for name in ("rgb", "depth", "semantic", "alpha"):
        assert getattr(ker, name).dtype == torch.float64
        assert _rel(getattr(ker, name), getattr(ref, name)) < 1e-10, name
    assert torch.equal(ker.median_depth, ref.median_depth)
    for name in PARAM_NAMES:
        assert g_ref[name].abs().max() > 0, name
        assert _rel(g_ker[name], g_ref[name]) < 1e-9, name
    cfg = FisherConfig(w_rgb=0.7, w_depth=2.0, w_semantic=0.5, all_params=True)
    f_ref = fisher_diagonal(g, cams, cfg, REF)
    f_ker = fisher_diagonal(g, cams, cfg, KER)
    for name in PARAM_NAMES:
        assert f_ref[name].abs().max() > 0, name
        assert f_ker[name].shape == f_ref[name].shape
        assert _rel(f_ker[name], f_ref[name]) < 1e-9, name


def test_kernel_matches_reference_float32():
    g = _map(600, 2, torch.float32)
    cams = _cams(torch.float32, 48, 36, n=2)
    _assert_cap_and_termination_active(g, cams)
    ref, g_ref = _loss_and_grads(g, cams, REF)
    ker, g_ker = _loss_and_grads(g, cams, KER)
    for name in ("rgb", "depth", "semantic", "alpha"):
        assert getattr(ker, name).dtype == torch.float32
        torch.testing.assert_close(getattr(ker, name), getattr(ref, name), rtol=1e-4, atol=2e-5)
    for name in PARAM_NAMES:
        assert g_ker[name].dtype == torch.float32
        assert _rel(g_ker[name], g_ref[name]) < 1e-4, name
    cfg = FisherConfig(all_params=True, w_semantic=1.0)
    f_ref = fisher_diagonal(g, cams, cfg, REF)
    f_ker = fisher_diagonal(g, cams, cfg, KER)
    for name in PARAM_NAMES:
        assert _rel(f_ker[name], f_ref[name]) < 1e-4, name


def test_kernel_fisher_matches_reference_on_cap_stack():
    # the stack of near-opaque Gaussians of test_gsmap_fisher (cap + termination on the optical axis)
    g = cap_stack_map()
    cams = Cameras.from_poses(np.eye(4), CameraIntrinsics(12, 10, 20.0, 20.0, 5.5, 4.5), torch.float64)
    cfg = FisherConfig(w_rgb=0.7, w_depth=3.0, w_semantic=1.0, all_params=True)
    f_ref = fisher_diagonal(g, cams, cfg, REF)
    f_ker = fisher_diagonal(g, cams, cfg, KER)
    for name in PARAM_NAMES:
        assert _rel(f_ker[name], f_ref[name]) < 1e-10, name
    a, b = render(g, cams, REF), render(g, cams, KER)
    torch.testing.assert_close(a.rgb, b.rgb, rtol=1e-12, atol=1e-14)


def test_kernel_batches_bands_and_threads():
    g = _map(300, 4)
    # one tall view: 4 interleaved row bands; 20 views: one band each
    one = _cams(torch.float64, 30, 50, n=1)
    many = _cams(torch.float64, 24, 18, n=20)
    assert raster_numba.num_bands(1, 50) == 4 and raster_numba.num_bands(20, 18) == 1
    for cams in (one, many):
        ref = render(g, cams, REF)
        a = render(g, cams, dataclasses.replace(KER, kernel_threads=1))
        b = render(g, cams, dataclasses.replace(KER, kernel_threads=2))
        assert torch.equal(a.rgb, b.rgb) and torch.equal(a.depth, b.depth)  # bitwise, whatever the thread count
        assert _rel(a.rgb, ref.rgb) < 1e-10
        _, ga = _loss_and_grads(g, cams, dataclasses.replace(KER, kernel_threads=1))
        _, gb = _loss_and_grads(g, cams, dataclasses.replace(KER, kernel_threads=2))
        for name in PARAM_NAMES:
            assert torch.equal(ga[name], gb[name]), name
        fa = fisher_diagonal(g, cams, FisherConfig(all_params=True), dataclasses.replace(KER, kernel_threads=1))
        fb = fisher_diagonal(g, cams, FisherConfig(all_params=True), dataclasses.replace(KER, kernel_threads=2))
        for name in PARAM_NAMES:
            assert torch.equal(fa[name], fb[name]), name
    # the batch equals one view at a time
    single = Cameras.from_poses(many.world_from_cam[7].numpy(), CameraIntrinsics(24, 18, 26.4, 26.4, 12.24, 8.82),
                                torch.float64)
    torch.testing.assert_close(render(g, many, KER).rgb[7], render(g, single, KER).rgb[0], rtol=1e-12, atol=1e-14)


def test_kernel_visibility_mass_and_edge_cases():
    g = _map(200, 5)
    cams = _cams(torch.float64, 32, 24, n=2)
    f = raster_numba.fisher_numba(g, cams, 1.0, 1.0, 0.0, KER)
    # visibility = sum over pixels of the composited weights: summed over Gaussians it is the rendered alpha
    alpha = render(g, cams, REF).alpha
    torch.testing.assert_close(f["visibility"].sum(1), alpha.sum((1, 2)), rtol=1e-10, atol=1e-12)
    # an empty map and a map entirely behind the camera render to zeros, with zero gradients and Fisher
    cam = Cameras.from_poses(np.eye(4), CameraIntrinsics(8, 6, 8.0, 8.0, 4.0, 3.0), torch.float64)
    behind = GaussianMap(**{k: v.detach().clone() for k, v in g.params().items()})
    behind.means[:, 2] = -behind.means[:, 2].abs() - 0.1
    for gm in (GaussianMap.empty(torch.float64), behind):
        gm.requires_grad_(True)
        out = render(gm, cam, KER)
        assert out.alpha.shape == (1, 6, 8) and float(out.alpha.abs().max()) == 0.0
        assert torch.isinf(out.median_depth).all()
        if len(gm):
            (out.rgb.sum() + out.depth.sum()).backward()
            assert float(gm.means.grad.abs().max()) == 0.0
        fi = fisher_diagonal(gm, cam, FisherConfig(all_params=True), KER)
        assert all(float(v.abs().sum()) == 0.0 for v in fi.values())
    with pytest.raises(ValueError, match="backend"):
        RenderConfig(backend="cuda")


def test_training_through_the_kernel_matches_reference():
    k = CameraIntrinsics.from_fov(64, 48, 60.0)
    views = [render_scene(p, k) for p in orbit_poses(2)]
    tc = TrainConfig(train_width=64, steps_per_view=4, densify_every=3)
    maps = []
    for rc in (REF, KER):
        m = GaussianMapper(MapConfig(render=rc, train=tc), dtype=torch.float64)
        stats = [m.add_view(v) for v in views]
        maps.append((m.map.detach(), stats))
    (a, sa), (b, sb) = maps
    assert len(a) == len(b)
    for name in PARAM_NAMES:
        torch.testing.assert_close(getattr(b, name), getattr(a, name), rtol=1e-7, atol=1e-9)
    for x, y in zip(sa, sb):
        np.testing.assert_allclose(y.losses, x.losses, rtol=1e-8)


def test_warm_up_is_once_per_process_and_cached_to_disk():
    raster_numba.warm_up()
    assert raster_numba.warm_up() == 0.0  # already warm in this process
    rn = raster_numba
    for fn in (rn._k_items, rn._k_forward, rn._k_backward, rn._k_fisher):
        assert fn.targetoptions.get("parallel") and fn.targetoptions.get("fastmath") is False
        assert type(fn._cache).__name__ != "NullCache", fn  # cache=True: machine code on disk


def test_float_sanity_of_separable_alpha():
    # alpha = o exp(-qv/2) exp(-qu/2) (separable) vs o exp(-q/2): the same to a few ulp
    q_u, q_v, o = 3.7, 1.9, 0.83
    assert math.isclose(o * math.exp(-0.5 * q_v) * math.exp(-0.5 * q_u), o * math.exp(-0.5 * (q_u + q_v)), rel_tol=1e-15)
