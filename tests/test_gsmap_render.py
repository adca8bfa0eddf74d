"""Renderer of the Gaussian map: hand-computed values, finite differences, chunking, memory."""
from __future__ import annotations

import math
import resource

import numpy as np
import pytest
import torch

from activegrasp_env.types import CameraIntrinsics
from policies.perception.gaussian_map.backend import render, render_view
from policies.perception.gaussian_map.cameras import Cameras
from policies.perception.gaussian_map.config import RenderConfig
from policies.perception.gaussian_map.gaussians import SH_C0, GaussianMap


def _map(means, scales, opacities, colors, sem=None, dtype=torch.float64) -> GaussianMap:
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=dtype)  # noqa: E731
    o = np.asarray(opacities, dtype=np.float64)
    n = len(o)
    return GaussianMap(
        means=t(means), log_scales=t(np.log(scales)), opacity_logits=t(np.log(o / (1 - o))),
        sh0=t((np.asarray(colors, dtype=np.float64) - 0.5) / SH_C0),
        semantic_logits=t(np.zeros(n) if sem is None else sem),
    )


def test_two_gaussians_hand_computed():
    # camera = world frame; 4x4 image, f = 10, principal point at the image centre (2, 2)
    k = CameraIntrinsics(4, 4, 10.0, 10.0, 2.0, 2.0)
    g = _map(
        means=[[0.0, 0.0, 1.0], [0.1, 0.0, 2.0]],  # A projects to (2, 2), B to (2.5, 2)
        scales=[0.1, 0.2],  # sigma_2d = 10 * 0.1 / 1 = 1 px and 10 * 0.2 / 2 = 1 px
        opacities=[0.6, 0.8],
        colors=[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        sem=[2.0, -1.0],
    )
    out = render_view(g, np.eye(4), k)
    # pixel (u=2, v=2) has its centre at (2.5, 2.5); V = 1^2 + 0.3 (dilation) = 1.3 px^2 for both
    a_a = 0.6 * math.exp(-0.5 * (0.5**2 + 0.5**2) / 1.3)
    a_b = 0.8 * math.exp(-0.5 * (0.0**2 + 0.5**2) / 1.3)
    w_a, w_b = a_a, a_b * (1 - a_a)
    rgb = out.rgb[0, 2, 2].numpy()
    np.testing.assert_allclose(rgb, [w_a, 0.0, w_b], rtol=1e-12, atol=1e-14)
    assert out.depth[0, 2, 2].item() == pytest.approx(w_a * 1.0 + w_b * 2.0, rel=1e-12)
    assert out.alpha[0, 2, 2].item() == pytest.approx(w_a + w_b, rel=1e-12)
    s_a, s_b = 1 / (1 + math.exp(-2.0)), 1 / (1 + math.exp(1.0))
    assert out.semantic[0, 2, 2].item() == pytest.approx(w_a * s_a + w_b * s_b, rel=1e-12)


def test_tiny_alpha_skipped():
    # one row of 8 pixels; Gaussian centred on pixel 0's centre with sigma_2d^2 = 1 + 0.3 px^2
    k = CameraIntrinsics(8, 1, 10.0, 10.0, 0.5, 0.5)
    g = _map([[0.0, 0.0, 1.0]], [0.1], [0.5], [[1.0, 1.0, 1.0]])
    a = render_view(g, np.eye(4), k).alpha[0, 0].numpy()
    expect = [0.5 * math.exp(-0.5 * j * j / 1.3) for j in range(8)]
    assert expect[3] > 1 / 255 > expect[4]
    np.testing.assert_allclose(a[:4], expect[:4], rtol=1e-12)
    assert (a[4:] == 0).all()  # alpha < 1/255: skipped


def test_alpha_cap_and_early_termination():
    k = CameraIntrinsics(1, 1, 10.0, 10.0, 0.5, 0.5)  # one pixel, its centre on the optical axis (q = 0)
    g = _map([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0], [0, 0, 4.0]], [0.1] * 4, [0.999, 0.98, 0.9, 0.1],
             [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
    rgb = render_view(g, np.eye(4), k).rgb[0, 0, 0].numpy()
    # 1st: alpha = min(0.99, 0.999) = 0.99, w = 0.99. 2nd: T = 0.01, T (1 - 0.98) = 2e-4 >= 1e-4, w = 0.0098.
    # 3rd: T (1 - 0.9) = 2e-5 < 1e-4 -> terminated; the 4th (which alone would keep T >= 1e-4) is dropped too.
    np.testing.assert_allclose(rgb, [0.99, 0.01 * 0.98, 0.0], rtol=1e-12, atol=0)


def test_near_culling_and_behind_camera():
    k = CameraIntrinsics(8, 8, 10.0, 10.0, 4.0, 4.0)
    g = _map([[0, 0, -1.0], [0, 0, 0.01]], [0.1, 0.1], [0.9, 0.9], [[1, 1, 1], [1, 1, 1]])
    out = render_view(g, np.eye(4), k)
    assert out.alpha.abs().max().item() == 0.0


def _random_map(n, seed, dtype=torch.float64, spread=0.1, depth=0.0):
    gen = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=gen, dtype=dtype)  # noqa: E731
    return GaussianMap(
        means=(r(n, 3) - 0.5) * spread + torch.tensor([0, 0, depth], dtype=dtype),
        log_scales=torch.log(0.01 + 0.02 * r(n)),
        opacity_logits=(r(n) - 0.5) * 3,
        sh0=(r(n, 3) - 0.5) * 3,
        semantic_logits=(r(n) - 0.5) * 4,
    )


def _look_at(eye, target):
    from policies.perception.gaussian_map.synthetic import look_at

    return look_at(np.asarray(eye, float), np.asarray(target, float))


def test_finite_difference_gradients_float64():
    g = _random_map(6, 1)
    k = CameraIntrinsics(12, 10, 14.0, 13.0, 6.2, 4.9)
    cams = Cameras.from_poses([_look_at([0.05, -0.3, 0.1], [0, 0, 0])], k, torch.float64)
    wr = torch.rand(10, 12, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64)

    def f(means, log_scales, opacity_logits, sh0, semantic_logits):
        o = render(GaussianMap(means, log_scales, opacity_logits, sh0, semantic_logits), cams)
        return (o.rgb[0] * wr).sum() + 3 * o.depth.sum() + 2 * o.semantic.sum() + o.alpha.sum()

    inputs = tuple(t.clone().requires_grad_(True) for t in g.params().values())
    assert torch.autograd.gradcheck(f, inputs, eps=1e-7, atol=1e-6, rtol=1e-5)


def test_chunking_gives_identical_images():
    g = _random_map(200, 2, dtype=torch.float32, spread=0.3)
    k = CameraIntrinsics(40, 30, 35.0, 35.0, 20.0, 15.0)
    cams = Cameras.from_poses([_look_at([0.0, -0.6, 0.3], [0, 0, 0]), _look_at([0.5, 0.3, 0.3], [0, 0, 0])], k)
    a = render(g, cams)
    b = render(g, cams, RenderConfig(max_pairs_per_chunk=500))
    for x, y in [(a.rgb, b.rgb), (a.depth, b.depth), (a.alpha, b.alpha), (a.semantic, b.semantic)]:
        torch.testing.assert_close(x, y, rtol=1e-5, atol=1e-6)
    # batched render == one view at a time
    c = render(g, Cameras.from_poses(cams.world_from_cam[1].double().numpy(), k))
    torch.testing.assert_close(a.rgb[1], c.rgb[0], rtol=1e-5, atol=1e-6)


def test_memory_bounded_256():
    g = _random_map(4000, 3, dtype=torch.float32, spread=0.4)
    g.log_scales.data.fill_(math.log(0.01))
    k = CameraIntrinsics.from_fov(256, 256, 60.0)
    cams = Cameras.from_poses(_look_at([0.0, -0.5, 0.4], [0, 0, 0]), k)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # MiB
    with torch.no_grad():
        out = render(g, cams)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    assert out.alpha.max() > 0.5
    assert after - before < 1500, f"peak RSS grew by {after - before:.0f} MiB"


def test_bad_inputs():
    k = CameraIntrinsics(8, 8, 10.0, 10.0, 4.0, 4.0)
    g = _random_map(3, 0)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        render_view(g, bad, k)
    with pytest.raises(ValueError, match="4, 4"):
        render_view(g, np.eye(3), k)
    g.means[0, 0] = float("nan")
    with pytest.raises(ValueError, match="means"):
        render_view(g, np.eye(4), k)
    with pytest.raises(ValueError):
        GaussianMap(torch.zeros(3, 3), torch.zeros(2), torch.zeros(3), torch.zeros(3, 3), torch.zeros(3))
