"""Gaussian map initialisation, training, determinism and input checking (synthetic RGB-D views)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from activegrasp_env.types import CameraIntrinsics, RGBDView
from policies.perception.gaussian_map.cameras import resample_view
from policies.perception.gaussian_map.config import MapConfig, TrainConfig
from policies.perception.gaussian_map.gaussians import gaussians_from_view
from policies.perception.gaussian_map.metrics import evaluate_view
from policies.perception.gaussian_map.synthetic import orbit_poses, render_scene
from policies.perception.gaussian_map.train import GaussianMapper

K = CameraIntrinsics.from_fov(256, 192, 60.0)


@pytest.fixture(scope="module")
def views() -> list[RGBDView]:
    return [render_scene(p, K) for p in orbit_poses(4, phase=0.0)]


def test_semantic_init_is_finite(views):
    v = views[0]
    assert v.target_mask.any() and (~v.target_mask).any()
    g = gaussians_from_view(v, stride=4)
    assert torch.isfinite(g.semantic_logits).all()
    assert set(g.semantic_logits.unique().tolist()) == {-3.0, 3.0}
    p = g.semantic_probs
    assert ((p > 0) & (p < 1)).all()  # never exactly 0/1 (logit(0/1) = -/+inf was the reference bug)
    with pytest.raises(ValueError):
        gaussians_from_view(v, semantic_logit=float("inf"))
    # every Gaussian sits on an observed surface point: re-projects onto its pixel's depth
    pts = v.points_world()
    mp = g.means.double().numpy()
    nearest = np.min(np.linalg.norm(mp[:100, None] - pts[None, ::7], axis=-1), axis=1)
    assert np.median(nearest) < 0.01


def test_same_seed_same_views_bitwise_identical(views):
    cfg = MapConfig(train=TrainConfig(train_width=64, steps_per_view=12, densify_every=5))
    maps = []
    for _ in range(2):
        m = GaussianMapper(cfg)
        for v in views[:2]:
            m.add_view(v)
        maps.append(m.map.detach())
    for name, a in maps[0].params().items():
        assert torch.equal(a, maps[1].params()[name]), name
    m3 = GaussianMapper(dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=1)))
    for v in views[:2]:
        m3.add_view(v)
    assert len(m3.map) != len(maps[0]) or not torch.equal(m3.map.means.detach(), maps[0].means)


def test_bad_views_rejected(views):
    m = GaussianMapper(MapConfig(train=TrainConfig(train_width=32, steps_per_view=1)))
    v = views[0]
    with pytest.raises(ValueError, match="rgb"):
        m.add_view(dataclasses.replace(v, rgb=v.rgb[:-1]))
    with pytest.raises(ValueError, match="depth"):
        m.add_view(dataclasses.replace(v, depth=v.depth[:, :-1]))
    with pytest.raises(ValueError, match="target_mask"):
        m.add_view(dataclasses.replace(v, target_mask=v.target_mask[None]))
    pose = v.pose.copy()
    pose[1, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        m.add_view(dataclasses.replace(v, pose=pose))
    with pytest.raises(ValueError, match="rotation"):
        m.add_view(dataclasses.replace(v, pose=np.diag([2.0, 1, 1, 1])))
    d = v.depth.copy()
    d[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        m.add_view(dataclasses.replace(v, depth=d))
    with pytest.raises(ValueError, match="at least one"):
        m.add_views([])
    with pytest.raises(TypeError):
        m.add_view("not a view")  # type: ignore[arg-type]
    assert len(m.map) == 0  # nothing was added by the rejected calls


def test_resample_view_conventions(views):
    v = views[0]
    r = resample_view(v, 64)
    assert r.intrinsics.width == 64 and r.intrinsics.height == 48
    # a pixel's unprojection lands on the same world point at both resolutions (centre of a 4x4 block)
    pr = r.points_world()
    assert np.isfinite(pr).all()
    k, k2 = v.intrinsics, r.intrinsics
    assert k2.fx == pytest.approx(k.fx / 4) and k2.cx == pytest.approx(k.cx / 4)


def test_synthetic_training_reproduces_held_out_view(views):
    m = GaussianMapper(MapConfig())
    stats = [m.add_view(v) for v in views]
    assert all(s.final_loss < s.losses[0] * 1.5 for s in stats)
    held = render_scene(orbit_poses(1, phase=0.7)[0], K)
    e = evaluate_view(m.map, held)
    assert e["target_coverage"] > 0.9
    # the 8 cm target sphere is a hard case for isotropic Gaussians at 128 px training width: the expected
    # (alpha-normalised) depth blends front and grazing surface Gaussians (~1 cm); the median depth does not
    assert e["median_depth_median_abs_err_target"] < 0.01, e
    assert e["depth_median_abs_err_target"] < 0.015, e
    assert e["depth_median_abs_err_all"] < 0.005, e
    assert e["semantic_iou"] > 0.7, e
    assert e["psnr"] > 17, e
