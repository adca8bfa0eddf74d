"""Point sets for the grasp model: DBSCAN keeps the largest cluster, FPS to 512, gradients reach the means."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch

from policies.perception.gaussian_map.gaussians import GaussianMap
from policies.perception.gaussian_map.config import PointsConfig
from policies.perception.gaussian_map.points import farthest_point_sampling, grasp_points


def _map_from(points: np.ndarray, target: np.ndarray, opacity: float = 0.9) -> GaussianMap:
    n = len(points)
    t = torch.as_tensor
    return GaussianMap(
        means=t(points, dtype=torch.float32),
        log_scales=torch.full((n,), math.log(0.003)),
        opacity_logits=torch.full((n,), math.log(opacity / (1 - opacity))),
        sh0=torch.zeros(n, 3),
        semantic_logits=torch.where(t(target), 3.0, -3.0).float(),
    )


def _blob(rng, centre, n, radius):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.asarray(centre) + d * radius * rng.uniform(0.0, 1.0, size=(n, 1)) ** (1 / 3)


def test_dbscan_keeps_largest_cluster_and_fps_512():
    rng = np.random.default_rng(0)
    big = _blob(rng, [0.5, 0.0, 0.05], 1500, 0.03)  # dense target: the largest cluster
    small = _blob(rng, [0.5, 0.2, 0.05], 200, 0.01)  # a smaller mislabelled clump, 17 cm away
    noise = rng.uniform([0.3, -0.3, 0.0], [0.7, 0.3, 0.2], size=(30, 3))  # isolated floaters
    bg = np.c_[rng.uniform(0.3, 0.7, (3000, 1)), rng.uniform(-0.2, 0.2, (3000, 1)), np.zeros((3000, 1))]
    pts = np.concatenate([big, small, noise, bg])
    target = np.r_[np.ones(len(big) + len(small) + len(noise), bool), np.zeros(len(bg), bool)]
    g = _map_from(pts, target)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the spec's settings work on a dense map: no fallback
        spec = grasp_points(g, PointsConfig(dbscan_eps=0.01, dbscan_min_samples=50))
        gp = grasp_points(g)  # and so does the density-aware default
    assert spec.messages == [] and gp.messages == []
    assert spec.coverage < gp.coverage  # the fixed 1 cm / 50 loses the blob's sparser rim
    assert gp.coverage == pytest.approx(len(big) / (len(big) + len(small) + len(noise)))  # exactly the big blob
    assert gp.foreground.shape == (512, 3) and gp.background.shape == (512, 3)
    assert len(set(gp.foreground_index.tolist())) == 512
    assert (gp.foreground_index < len(big)).all()  # only the big blob survives
    assert (gp.background_index >= len(big) + len(small) + len(noise)).all()
    assert torch.linalg.norm(gp.background - gp.centre, dim=1).max() <= 0.15 + 1e-6
    torch.testing.assert_close(gp.centre, torch.tensor([0.5, 0.0, 0.05]), atol=0.005, rtol=0)
    # deterministic
    gp2 = grasp_points(g)
    assert torch.equal(gp.foreground_index, gp2.foreground_index)
    assert torch.equal(gp.background_index, gp2.background_index)


def test_points_gradient_flows_to_means():
    rng = np.random.default_rng(1)
    pts = np.concatenate([_blob(rng, [0, 0, 0.05], 800, 0.02), rng.uniform(-0.1, 0.1, (600, 3))])
    target = np.r_[np.ones(800, bool), np.zeros(600, bool)]
    g = _map_from(pts, target).requires_grad_(True)
    gp = grasp_points(g)
    w_f, w_b = torch.randn(512, 3), torch.randn(512, 3)
    ((gp.foreground * w_f).sum() + (gp.background * w_b).sum()).backward()
    expect = torch.zeros(len(pts), 3)
    expect.index_add_(0, gp.foreground_index, w_f)
    expect.index_add_(0, gp.background_index, w_b)
    torch.testing.assert_close(g.means.grad, expect)
    torch.testing.assert_close(gp.foreground, g.means.detach()[gp.foreground_index])


def test_sparse_map_falls_back_with_message():
    rng = np.random.default_rng(2)
    fg = _blob(rng, [0, 0, 0.05], 120, 0.04)  # far too sparse for eps=1 cm, min_samples=50
    bg = rng.uniform(-0.1, 0.1, (100, 3))
    g = _map_from(np.concatenate([fg, bg]), np.r_[np.ones(120, bool), np.zeros(100, bool)])
    with pytest.warns(UserWarning, match="DBSCAN"):
        gp = grasp_points(g, PointsConfig(dbscan_eps=0.01, dbscan_min_samples=50))  # the fixed settings of the spec
    assert any("min_samples" in m for m in gp.messages)
    assert any("repeated cyclically" in m for m in gp.messages)
    assert gp.foreground.shape == (512, 3)
    assert (gp.foreground_index < 120).all()
    # the density-aware default adapts eps to the sparse blob: no fallback, the whole blob is kept
    with pytest.warns(UserWarning, match="repeated cyclically"):
        gd = grasp_points(g)
    assert not any("DBSCAN" in m for m in gd.messages)
    assert gd.coverage == 1.0 and gd.unique_foreground == 120 and 0.005 < gd.eps <= 0.03
    # fewer than 512 unique points: the FPS order is repeated, each Gaussian 4 or 5 times (512 = 4 * 120 + 32)
    counts = torch.bincount(gd.foreground_index, minlength=120)[:120]
    assert set(counts.tolist()) == {4, 5}
    torch.testing.assert_close(gd.foreground[:120], gd.foreground[120:240])
    # no foreground at all: a clear error
    g2 = _map_from(bg, np.zeros(100, bool))
    with pytest.raises(ValueError, match="no foreground"):
        grasp_points(g2)


def test_fps_deterministic_start_and_spread():
    pts = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [0.1, 0, 0], [0.5, 0, 0], [-1.0, 0, 0]])
    idx = farthest_point_sampling(pts, 3)
    assert idx[0] == 2  # nearest to the centroid (0.12, 0, 0)
    assert set(idx[1:].tolist()) == {1, 4}
    with pytest.raises(ValueError):
        farthest_point_sampling(pts[:0], 3)
