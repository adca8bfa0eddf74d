"""Acceptance on the real simulator: a map trained on PyBullet views of a YCB clutter scene reproduces a
held-out view (target depth median error <= 1 cm, semantic IoU >= 0.7; PSNR reported)."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sim_views(ycb_dir):  # ycb_dir (tests/conftest.py): skips locally when unset, fails in CI
    from activegrasp_env.config import SceneConfig, WorldConfig
    from activegrasp_env.geometry import look_at
    from activegrasp_env.world import World

    world = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": ycb_dir}, scene=SceneConfig(num_objects=10)))
    try:
        world.reset(seed=0)
        c = np.asarray(world.target_position(), dtype=np.float64)
        train = []
        for a in np.linspace(0.0, 2 * np.pi, 7)[:-1][:4]:  # 4 views, 60 degrees apart, 35 cm out, 30 cm up
            train.append(world.render(look_at(c + np.array([0.35 * np.cos(a), 0.35 * np.sin(a), 0.30]), c)))
        held = world.render(look_at(c + np.array([0.35 * np.cos(0.5), 0.35 * np.sin(0.5), 0.32]), c))
    finally:
        world.close()
    return train, held


def test_map_reproduces_held_out_sim_view(sim_views):
    from policies.perception.gaussian_map.metrics import evaluate_view
    from policies.perception.gaussian_map.points import grasp_points
    from policies.perception.gaussian_map.train import GaussianMapper

    train, held = sim_views
    assert held.target_mask.sum() > 500, "target not visible in the held-out view"
    m = GaussianMapper()
    stats = [m.add_view(v) for v in train]
    e = evaluate_view(m.map, held)
    print(
        f"\nsim held-out view: PSNR {e['psnr']:.2f} dB, target depth median |err| "
        f"{1000 * e['depth_median_abs_err_target']:.1f} mm (median-depth render "
        f"{1000 * e['median_depth_median_abs_err_target']:.1f} mm), IoU {e['semantic_iou']:.3f}, "
        f"coverage {e['target_coverage']:.3f}, N {len(m.map)}, update s/view {[round(s.seconds, 2) for s in stats]}"
    )
    assert e["target_coverage"] > 0.9
    assert e["depth_median_abs_err_target"] <= 0.01
    assert e["semantic_iou"] >= 0.7
    assert e["psnr"] > 15.0
    gp = grasp_points(m.map)
    assert gp.foreground.shape == (512, 3)
    # the kept foreground cluster lies on the target: within 10 cm of the visible target surface's centroid
    seen = held.points_world(held.target_mask).mean(0)
    assert np.linalg.norm(gp.centre.numpy() - seen) < 0.1
