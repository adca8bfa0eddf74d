"""The antipodal grasp policy: synthetic point clouds (geometry, ranking, determinism, errors) and the real simulator."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from activegrasp_env.geometry import look_at, quat_to_matrix
from activegrasp_env.types import CameraIntrinsics, Outcome, RGBDView
from policies.grasping import AntipodalConfig, AntipodalGraspPolicy, GraspPolicy


# -- synthetic views: ray-cast analytic shapes on a table ------------------------------------------------------
def _raycast_view(eye, target, shape: str, size, res: int = 256) -> RGBDView:
    """Render depth + target mask of a box (half extents) or upright cylinder (radius, height) standing at the origin on z = 0."""
    k = CameraIntrinsics.from_fov(res, res, 60.0)
    T = look_at(np.asarray(eye, float), np.asarray(target, float))
    v, u = np.mgrid[0:res, 0:res]
    d_cam = np.stack([(u + 0.5 - k.cx) / k.fx, (v + 0.5 - k.cy) / k.fy, np.ones_like(u, float)], -1).reshape(-1, 3)
    d = d_cam @ T[:3, :3].T  # world ray per unit camera depth
    o = T[:3, 3]
    n = len(d)
    t_obj = np.full(n, np.inf)
    if shape == "box":
        h = np.asarray(size, float)
        lo, hi = np.array([-h[0], -h[1], 0.0]), np.array([h[0], h[1], 2 * h[2]])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - o) / d, (hi - o) / d
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmax > 0)
        t_obj[hit] = tmin[hit]
    else:
        r, hgt = size
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
        c = o[0] ** 2 + o[1] ** 2 - r * r
        disc = b * b - 4 * a * c
        ok = disc > 0
        ts = np.where(ok, (-b - np.sqrt(np.where(ok, disc, 0))) / (2 * a), np.inf)
        z = o[2] + ts * d[:, 2]
        side = ok & (z >= 0) & (z <= hgt)
        t_obj[side] = ts[side]
        tc = (hgt - o[2]) / d[:, 2]  # top cap
        pc = o + tc[:, None] * d
        cap = (tc > 0) & (pc[:, 0] ** 2 + pc[:, 1] ** 2 <= r * r)
        t_obj = np.where(cap, np.minimum(t_obj, tc), t_obj)
    with np.errstate(divide="ignore"):
        t_tab = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    tab_ok = np.isfinite(t_tab)
    p_tab = o + np.where(tab_ok, t_tab, 0)[:, None] * d
    t_tab[np.any(np.abs(p_tab[:, :2]) > 0.4, axis=1)] = np.inf
    depth = np.minimum(t_obj, t_tab).reshape(res, res).astype(np.float32)  # t is camera z (d has unit camera z)
    mask = (t_obj <= t_tab).reshape(res, res) & np.isfinite(t_obj).reshape(res, res)
    rgb = np.zeros((res, res, 3), np.uint8)
    return RGBDView(rgb, depth, mask, T, k)


def _views(shape, size, n=3, dist=0.4, elev=55.0):
    c = np.array([0.0, 0.0, 0.03])
    out = []
    for i in range(n):
        az = np.radians(120.0 * i + 180.0)
        e = np.radians(elev)
        eye = c + dist * np.array([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.sin(e)])
        out.append(_raycast_view(eye, c, shape, size))
    return out


@pytest.fixture(scope="module")
def box_views():
    return _views("box", (0.025, 0.05, 0.03))  # 5 x 10 x 6 cm


@pytest.fixture(scope="module")
def cyl_views():
    return _views("cyl", (0.03, 0.09))  # 6 cm diameter, 9 cm tall


def _check_rows(g, max_grasps):
    assert g.shape == (max_grasps, 8)
    real = ~np.isnan(g).all(axis=1)
    assert real.any()
    n = int(real.sum())
    assert real[:n].all() and not real[n:].any(), "NaN padding must come after the real rows"
    rows = g[:n]
    assert np.all(np.isfinite(rows))
    assert np.allclose(np.linalg.norm(rows[:, 3:7], axis=1), 1.0, atol=1e-9)
    assert np.all((rows[:, 7] > 0) & (rows[:, 7] <= 0.08 + 1e-12))
    return rows


def test_policy_satisfies_the_protocol():
    pol = AntipodalGraspPolicy()
    assert isinstance(pol, GraspPolicy) and pol.name == "antipodal"


def test_box_grasps_are_antipodal_across_the_narrow_side(box_views):
    pol = AntipodalGraspPolicy()
    rows = _check_rows(pol(box_views, max_grasps=16, seed=1), 16)
    for r in rows:
        R = quat_to_matrix(r[3:7])
        assert np.isclose(np.linalg.det(R), 1.0)
        y, z = R[:, 1], R[:, 2]
        assert z[2] < -0.4, "approach from above"
        # The 5 cm side is the only one that fits in 8 cm: fingers close along world x.
        assert abs(y[0]) > np.cos(np.radians(30)), y
        assert 0.05 <= r[7] <= 0.08
        # Centred on the box, below its top, above the table.
        assert abs(r[0]) < 0.012 and abs(r[1]) < 0.05
        assert 0.01 < r[2] < 0.06
    best = quat_to_matrix(rows[0, 3:7])
    assert best[2, 2] < -0.85, "the best grasp is (nearly) top-down"
    assert pol.last_info["feasible"] >= len(rows)


def test_cylinder_grasps_close_through_the_axis(cyl_views):
    pol = AntipodalGraspPolicy()
    rows = _check_rows(pol(cyl_views, max_grasps=8, seed=0), 8)
    for r in rows:
        R = quat_to_matrix(r[3:7])
        y = R[:, 1]
        # Closing line passes near the axis: distance from the axis (z) to the line through r along y.
        p = r[:3]
        d_axis = np.linalg.norm(np.cross(np.array([-p[0], -p[1], 0.0]), y)[2])
        assert d_axis < 0.012
        assert r[7] >= 0.06  # at least the diameter
        assert 0.03 < r[2] < 0.09


def test_ranking_is_sorted_and_deterministic(box_views):
    pol = AntipodalGraspPolicy()
    a = pol(box_views, max_grasps=12, seed=3)
    b = AntipodalGraspPolicy()(box_views, max_grasps=12, seed=3)
    assert np.array_equal(a, b, equal_nan=True)
    c = pol(box_views, max_grasps=12, seed=4)
    assert not np.array_equal(a, c, equal_nan=True)  # another seed samples other anchors
    # Scores are internal; the ranking must prefer top-down approaches on this unobstructed box.
    z = np.array([quat_to_matrix(r[3:7])[2, 2] for r in a if np.isfinite(r).all()])
    assert z[0] <= np.median(z) + 1e-9
    # Default seed (None -> config.seed) is deterministic too.
    assert np.array_equal(pol(box_views), pol(box_views), equal_nan=True)


def test_nan_padding_when_there_is_no_target_or_no_view(box_views):
    pol = AntipodalGraspPolicy()
    g = pol([], max_grasps=5)
    assert g.shape == (5, 8) and np.isnan(g).all()
    v = box_views[0]
    empty = RGBDView(v.rgb, v.depth, np.zeros_like(v.target_mask), v.pose, v.intrinsics)
    assert np.isnan(pol([empty], max_grasps=4)).all()
    # A target too wide for the gripper (30 x 30 cm box): nothing feasible, all NaN.
    wide = _views("box", (0.15, 0.15, 0.03), n=2)
    assert np.isnan(pol(wide, max_grasps=4)).all()


def test_bad_inputs_raise_value_error(box_views):
    pol = AntipodalGraspPolicy()
    v = box_views[0]
    with pytest.raises(ValueError, match="max_grasps"):
        pol(box_views, max_grasps=0)
    with pytest.raises(ValueError, match="target_mask shape"):
        pol([RGBDView(v.rgb, v.depth, v.target_mask[:10], v.pose, v.intrinsics)])
    with pytest.raises(ValueError, match="depth"):
        pol([RGBDView(v.rgb, v.depth[None], v.target_mask, v.pose, v.intrinsics)])
    with pytest.raises(ValueError, match="pose"):
        pol([RGBDView(v.rgb, v.depth, v.target_mask, np.eye(3), v.intrinsics)])
    bad = v.pose.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="pose"):
        pol([RGBDView(v.rgb, v.depth, v.target_mask, bad, v.intrinsics)])
    with pytest.raises(ValueError, match="intrinsics"):
        pol([RGBDView(v.rgb, v.depth, v.target_mask, v.pose, CameraIntrinsics.from_fov(320, 240, 60))])
    with pytest.raises(ValueError):
        AntipodalConfig(friction_cone_deg=95)
    with pytest.raises(ValueError):
        AntipodalConfig(max_width=0.1)


# -- the real simulator ---------------------------------------------------------------------------------------
def render_views(world, n: int = 3, dist: float = 0.4, elev_deg: float = 55.0):
    """n views around the target, from above, spread over 240 degrees of azimuth centred on the robot side."""
    c = world.target_position()
    e = np.radians(elev_deg)
    views = []
    for k in range(n):
        az = np.pi + (k - (n - 1) / 2) * np.radians(120.0 if n > 1 else 0.0)
        eye = c + dist * np.array([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.sin(e)])
        views.append(world.render(look_at(eye, c)))
    return views


def test_ycb_single_objects_are_grasped(ycb_world):
    # One simulated grasp per object is one draw of a contact-rich, chaotic outcome whose last bits depend on the
    # host (libm, BLAS kernels); 8 of 12 YCB singles succeed overall. So 3 of these 4 clear cases, not all 4.
    w = ycb_world
    results = {}
    for name in ("tomato_soup_can", "banana", "foam_brick", "mustard_bottle"):
        w.single_object_scene(name)
        res = w.execute_grasps(AntipodalGraspPolicy()(render_views(w), max_grasps=16, seed=0))
        results[name] = (res.outcome.value, res.executed_index, res.reason)
    print(results)
    assert sum(o == Outcome.SUCCESS.value for o, _, _ in results.values()) >= 3, results


ROOT = Path(__file__).resolve().parents[1]


def _clutter_rate(world, seeds, scene_dir: str | None = None):
    """Outcomes of the antipodal policy on the scenes of ``seeds``: generated, or loaded from the shipped files
    ``<scene_dir>/<seed:04d>.json`` (the benchmark's fixed scenes; loading takes 1 s where generating a YCB scene
    takes about 20)."""
    from activegrasp_env.scene import Scene

    pol = AntipodalGraspPolicy()
    outcomes = []
    for s in seeds:
        if scene_dir is None:
            world.reset(s)
        else:
            world.load_scene(Scene.load(ROOT / scene_dir / f"{s:04d}.json"))
        outcomes.append(world.execute_grasps(pol(render_views(world), max_grasps=16, seed=s)).outcome)
    return outcomes


@pytest.mark.slow
def test_ycb_clutter_success_rate(ycb_world):
    outcomes = _clutter_rate(ycb_world, range(8), scene_dir="assets/scenes/ycb")
    rate = np.mean([o is Outcome.SUCCESS for o in outcomes])
    print(f"YCB clutter: {rate:.0%} success over {len(outcomes)} scenes: {[o.value for o in outcomes]}")
    # measured 5 of 8 on the shipped scenes 0000-0007 (and on the same seeds generated afresh); at a per-scene
    # success of 0.6, fewer than 2 of 8 happen 0.9 % of the time
    assert rate >= 0.25, [o.value for o in outcomes]


@pytest.mark.slow
def test_procedural_clutter_success_rate():
    from activegrasp_env.world import World

    w = World()
    try:
        outcomes = _clutter_rate(w, range(6), scene_dir="assets/scenes/procedural")
    finally:
        w.close()
    rate = np.mean([o is Outcome.SUCCESS for o in outcomes])
    print(f"procedural clutter: {rate:.0%} success over {len(outcomes)} scenes: {[o.value for o in outcomes]}")
    # measured 6 of 6 on the shipped scenes 0000-0005; at a per-scene success of 0.8, fewer than 2 of 6 happen
    # 0.2 % of the time
    assert rate >= 0.25, [o.value for o in outcomes]
