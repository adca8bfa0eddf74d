"""View selectors with a gain: the registry, the TSDF, Breyer et al. and FisherRF on known-answer scenes and the real env."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import activegrasp_env  # noqa: F401  (registers the env ids)
from activegrasp_env.geometry import invert, look_at
from activegrasp_env.observation import views_from_observation
from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses
from activegrasp_env.types import CameraIntrinsics, Outcome
from policies.perception.gaussian_map.synthetic import TARGET, render_scene
from policies.perception.tsdf import TSDFConfig, TSDFVolume
from policies.views import (RandomViewSelector, SelectorNotFoundError, ViewSelector, available_selectors, make_selector,
                            register_selector, selector_class, unregister_selector)
from policies.views.breyer import BreyerConfig, BreyerSelector, breyer_gain, pixel_rays

ROOT = Path(__file__).resolve().parents[1]
K256 = CameraIntrinsics.from_fov(256, 256, 60.0)
CENTRE = np.array(TARGET.centre)


def _around(az_deg: float, el_deg: float = 35.0, r: float = 0.45, centre=CENTRE) -> np.ndarray:
    """A camera ``r`` from ``centre`` at azimuth / elevation (degrees), looking at it."""
    a, e = np.radians(az_deg), np.radians(el_deg)
    return look_at(centre + r * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]), centre)


def _observation(views, candidate_poses, mask=None, centre=CENTRE) -> dict:
    """An env-style observation holding ``views`` (depth inf -> 0, as the env stores it); the candidates look at
    ``centre``."""
    k = views[0].intrinsics
    n = len(candidate_poses)
    return {
        "rgb": np.stack([v.rgb for v in views]),
        "depth": np.stack([np.where(np.isfinite(v.depth), v.depth, 0.0) for v in views]).astype(np.float32),
        "mask": np.stack([v.target_mask for v in views]).astype(np.uint8),
        "view_valid": np.ones(len(views), np.int8),
        "camera_poses": np.stack([v.pose for v in views]),
        "intrinsics": k.K,
        "candidate_centre": np.array(centre, dtype=np.float64),
        "candidate_poses": np.stack(candidate_poses),
        "candidate_mask": np.ones(n, np.int8) if mask is None else np.asarray(mask, np.int8),
        "views_taken": len(views),
        "views_left": 2,
    }


# ------------------------------------------------------------------------------------------------ registry
def test_registry_names_and_construction():
    assert {"random", "fisherrf", "breyer", "activegrasp"} <= set(available_selectors())
    assert set(available_selectors(importable_only=True)) >= {"random", "fisherrf", "breyer"}
    sel = make_selector("random", seed=3)
    assert isinstance(sel, RandomViewSelector)
    assert make_selector(sel) is sel  # an instance passes through
    assert isinstance(make_selector("breyer", downsample=4), BreyerSelector)
    assert make_selector("breyer", downsample=4).config.downsample == 4
    means = make_selector("activegrasp-means", threads=1)  # the variant: lambda on the means only, overrides still apply
    assert means.name == "activegrasp-means" and means.config.gain.lambda_parameters == ("means",)
    assert means.config.threads == 1 and make_selector("activegrasp-eq9").config.gain.lambda_parameters is None
    assert make_selector("activegrasp-eq9").config.gain.hessian_lambda == 1e-4  # the printed Eq. 9
    assert make_selector("activegrasp").config.gain.hessian_lambda == 0.0  # the form the authors ran
    assert selector_class("policies.views.random:RandomViewSelector") is RandomViewSelector  # by import path
    with pytest.raises(TypeError, match="could not construct selector 'random'"):
        make_selector("random", no_such_option=1)


def test_activegrasp_scores_with_the_grasp_policys_model_unless_pinned():
    """The runner's build() offers the grasp policy to the selector: ActiveGrasp takes its energy model (the same
    object, so gain and grasps come from one model), the -v1model variants and a given checkpoint keep v1's."""
    import hashlib

    from benchmarks.methods import build, parse_method
    from policies.grasping.ebm.policy import DEFAULT_CHECKPOINT

    v1 = hashlib.sha256(Path(DEFAULT_CHECKPOINT).read_bytes()).hexdigest()
    v2 = hashlib.sha256((Path(DEFAULT_CHECKPOINT).parent / "ebm_v2.pt").read_bytes()).hexdigest()
    sel, pol = build(parse_method("activegrasp+ebm-v2-centred"))
    assert sel.model is pol.model and sel.model_sha256 == pol.checkpoint_sha256 == v2
    sel, pol = build(parse_method("activegrasp-eq9+ebm-v2-centred"))
    assert sel.model is pol.model and sel.model_sha256 == v2
    for name in ("activegrasp-v1model+ebm-v2-centred", "activegrasp-eq9-v1model+ebm-v2-centred"):
        sel, pol = build(parse_method(name))
        assert sel.model is not pol.model and sel.model_sha256 == v1 and pol.checkpoint_sha256 == v2
    assert build(parse_method("activegrasp-eq9-v1model"))[0].config.gain.hessian_lambda == 1e-4  # still Eq. 9
    sel, pol = build(parse_method("activegrasp+antipodal"))  # no energy model to take: v1's file
    assert sel.model_sha256 == v1
    pinned = make_selector("activegrasp", checkpoint=str(DEFAULT_CHECKPOINT))
    assert not pinned.use_grasp_policy(build(parse_method("random+ebm-v2-centred"))[1]) and pinned.model_sha256 == v1
    assert not make_selector("fisherrf").use_grasp_policy(pol) and make_selector("fisherrf").model_sha256 is None


def test_unknown_name_says_did_you_mean_and_lists_the_names():
    with pytest.raises(SelectorNotFoundError, match=r"did you mean 'fisherrf'\?.*allowed names: \['activegrasp', 'activegrasp-eq9', 'activegrasp-eq9-v1model', 'activegrasp-means', 'activegrasp-v1model', 'breyer'"):
        make_selector("fisher_rf")
    with pytest.raises(ValueError, match="did you mean 'breyer'"):  # SelectorNotFoundError is a ValueError
        make_selector("Breier")
    with pytest.raises(SelectorNotFoundError, match="unknown view selector 'zzz'; allowed names"):
        make_selector("zzz")


def test_bad_import_paths_are_clear_errors():
    with pytest.raises(SelectorNotFoundError, match="module 'no_such_package.sub' not found"):
        make_selector("no_such_package.sub:Thing")
    with pytest.raises(SelectorNotFoundError, match="has no attribute 'Nope'.*RandomViewSelector"):
        make_selector("policies.views.random:Nope")
    with pytest.raises(SelectorNotFoundError, match="must look like 'package.module:ClassName'"):
        make_selector("a:b:c")
    if "activegrasp" not in available_selectors(importable_only=True):  # registered before its module exists
        with pytest.raises(SelectorNotFoundError, match="policies.views.activegrasp"):
            make_selector("activegrasp")


def test_a_class_that_is_not_a_view_selector_is_refused():
    with pytest.raises(TypeError, match="does not subclass policies.views.ViewSelector"):
        make_selector("collections:OrderedDict")
    with pytest.raises(TypeError, match="not a class"):
        make_selector("policies.views.base:available")
    with pytest.raises(TypeError, match="does not subclass"):
        register_selector("my_dict", dict)


def test_user_selectors_register_by_class_and_by_path():
    class Mine(ViewSelector):
        def score(self, observation):
            return np.arange(len(observation["candidate_mask"]), dtype=float)

    register_selector("mine", Mine)
    try:
        assert "mine" in available_selectors()
        assert make_selector("mine").select({"candidate_mask": np.array([1, 1, 0], np.int8)}) == 1
        with pytest.raises(ValueError, match="already registered"):
            register_selector("mine", Mine)
        register_selector("mine", "policies.views.random:RandomViewSelector", overwrite=True)  # lazy path
        assert isinstance(make_selector("mine"), RandomViewSelector)
    finally:
        unregister_selector("mine")
    assert "mine" not in available_selectors()
    with pytest.raises(ValueError, match="without ':'"):
        register_selector("a:b", Mine)


def test_importing_the_registry_loads_neither_torch_nor_the_map():
    code = ("import sys, policies.views as v; v.available_selectors(importable_only=True); "
            "assert 'torch' not in sys.modules and 'policies.views.fisherrf' not in sys.modules, 'eager import'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)


def test_view_speed_specs_take_a_grasp_checkpoint_for_activegrasp_only(tmp_path):
    from benchmarks.speed.views import build_selector

    sel = build_selector(f"activegrasp={ROOT / 'assets' / 'models' / 'ebm_ycbcal.pt'}")
    assert sel.name == "activegrasp" and sel.config.checkpoint.endswith("ebm_ycbcal.pt")
    assert sel.model.calibration_temperature == pytest.approx(2.507, abs=1e-3)  # that file's T_cal (ebm.pt: 1.571)
    with pytest.raises(ValueError, match="only activegrasp, activegrasp-eq9, activegrasp-means take"):
        build_selector("fisherrf=x.pt")
    with pytest.raises(FileNotFoundError, match="no checkpoint file"):
        build_selector(f"activegrasp={tmp_path / 'missing.pt'}")
    assert build_selector("random").name == "random"


# ------------------------------------------------------------------------------------------------ TSDF
def test_tsdf_of_a_plane_at_known_depth_crosses_zero_there():
    cfg = TSDFConfig()
    d = 0.4  # a fronto-parallel plane 0.4 m below a camera at z = 0.5 looking straight down: the plane is z = 0.1
    pose = look_at(np.array([0.0, 0.0, 0.5]), np.zeros(3))
    vol = TSDFVolume.centred([0.0, 0.0, 0.1], cfg)
    mask = np.zeros((256, 256), bool)
    mask[:, 128:] = True
    vol.integrate(np.full((256, 256), d, np.float32), K256, pose, mask)
    vals = vol.values()
    z = vol.origin[2] + (np.arange(cfg.resolution) + 0.5) * cfg.voxel_size
    col = vals[20, 20]  # the column at x = y = 3.75 mm
    assert np.allclose(col[np.isfinite(col)], np.clip((z - 0.1) / cfg.truncation, -1, 1)[np.isfinite(col)], atol=1e-6)
    k = int(np.nonzero((col[:-1] < 0) & (col[1:] > 0))[0][0])  # the sign change along +z
    zc = z[k] + (z[k + 1] - z[k]) * (-col[k]) / (col[k + 1] - col[k])
    assert abs(zc - 0.1) < 1e-6
    assert np.isnan(col[z < 0.1 - cfg.truncation - 1e-9]).all() and np.isfinite(col[z > 0.1 - cfg.truncation + 1e-9]).all()
    assert np.all(col[z > 0.1 + cfg.truncation] == 1.0)  # free space in front reads +1
    p = vol.target_probability().reshape(-1)
    pc = (vol.voxel_centres() - pose[:3, 3]) @ pose[:3, :3]  # camera frame
    u = np.floor(K256.fx * pc[:, 0] / pc[:, 2] + K256.cx)
    band = np.isfinite(p)
    assert band.sum() > 1000
    assert np.all(p[band & (u >= 128)] == 1.0) and np.all(p[band & (u < 128)] == 0.0)  # the masked half is target


def test_tsdf_of_an_oblique_table_view_puts_the_surface_on_the_table():
    pose = look_at(np.array([0.35, 0.12, 0.4]), np.zeros(3))
    view = render_scene(pose, K256, spheres=())
    vol = TSDFVolume.centred([0.0, 0.0, 0.0])
    vol.integrate_view(view)
    vals, z = vol.values(), vol.origin[2] + (np.arange(40) + 0.5) * vol.voxel_size
    errs = []
    for i in range(10, 30, 3):
        for j in range(10, 30, 3):
            col = vals[i, j]
            ks = np.nonzero((col[:-1] < 0) & (col[1:] > 0))[0]
            assert len(ks) == 1, (i, j, col)
            k = ks[0]
            errs.append(z[k] + (z[k + 1] - z[k]) * (-col[k]) / (col[k + 1] - col[k]))
    assert np.max(np.abs(errs)) < 3e-3, errs  # within a pixel footprint of z = 0 (half a voxel is 3.75 mm)


# ------------------------------------------------------------------------------------------------ Breyer
def test_pixel_rays_start_at_the_camera_and_pass_through_the_point_seen():
    rng = np.random.default_rng(0)
    for _ in range(5):
        eye = rng.uniform([-0.4, -0.4, 0.2], [0.4, 0.4, 0.6])
        X = rng.uniform(-0.05, 0.05, 3)
        T = look_at(eye, X + rng.uniform(-0.03, 0.03, 3))  # X is near, not at, the image centre
        roll = rng.uniform(-np.pi, np.pi)  # and the camera is rolled about its axis, as the env's candidates are
        Rz = np.array([[np.cos(roll), -np.sin(roll), 0], [np.sin(roll), np.cos(roll), 0], [0, 0, 1]])
        T[:3, :3] = T[:3, :3] @ Rz
        pc = invert(T) @ np.append(X, 1.0)
        u, v = K256.fx * pc[0] / pc[2] + K256.cx, K256.fy * pc[1] / pc[2] + K256.cy
        o, d = pixel_rays(T, K256.K, [np.floor(u)], [np.floor(v)])
        assert np.allclose(o, eye)
        dist = np.linalg.norm(np.cross(X - o, d[0]))
        assert dist <= 0.75 * pc[2] / K256.fx, dist  # within the pixel's footprint at X's depth
        o_bad, d_bad = pixel_rays(invert(T), K256.K, [np.floor(u)], [np.floor(v)])  # the reference's inverse pose
        assert np.linalg.norm(np.cross(X - o_bad, d_bad[0])) > 0.02


def test_a_camera_looking_at_a_voxel_behind_a_surface_counts_it():
    vol = TSDFVolume.centred(CENTRE)
    idx = (25, 12, 18)
    vol.tsdf[idx], vol.weight[idx] = -0.5, 1.0  # one voxel seen from behind (TSDF in (-1, 0)); all else unobserved
    lo = vol.origin + np.array(idx) * vol.voxel_size + 1e-6
    hi = lo + vol.voxel_size - 2e-6
    centre = (lo + hi) / 2
    cfg = BreyerConfig(downsample=1)
    eye = centre + np.array([0.3, -0.2, 0.25])
    T = look_at(eye, centre)
    T_away = look_at(eye, centre + np.array([0.0, 0.6, 0.0]))  # the voxel is outside its field of view
    g = breyer_gain(vol, lo, hi, np.stack([T, T_away, invert(T)]), K256.K, 256, 256, cfg)
    assert g.tolist() == [1, 0, 0]
    vol.tsdf[idx] = 0.5  # seen from the front: free space, not counted
    assert breyer_gain(vol, lo, hi, T[None], K256.K, 256, 256, cfg).tolist() == [0]


def _sphere_observation(taken_az, candidate_az):
    views = [render_scene(_around(a), K256) for a in taken_az]
    return _observation(views, [_around(a) for a in candidate_az])


def test_breyer_prefers_the_hidden_side_and_tracks_the_views():
    cand = [0, 10, 90, 150, 180, 200]
    obs = _sphere_observation([0], cand)
    sel = BreyerSelector()
    scores = sel.score(obs)
    s = dict(zip(cand, scores))
    assert s[0] == 0 and s[10] == 0  # re-seeing the seen side: the rays stop at the seen surface
    assert s[180] > 10 and s[150] > 10 and s[180] > s[90]
    assert set(sel.last_timings) == {"map_update", "raycast", "gain"}
    assert sel.last_info["centre_source"] == "target points"
    assert np.linalg.norm(sel.last_info["centre"] - CENTRE) < 0.04
    assert sel.tsdf.num_views == 1
    sel.score(obs)
    assert sel.tsdf.num_views == 1  # the same view is not fused twice
    obs2 = _sphere_observation([0, 180], cand)
    after = dict(zip(cand, sel.score(obs2)))
    assert sel.tsdf.num_views == 2 and after[180] < s[180]  # once taken, the hidden side is no longer hidden
    sel.score(_sphere_observation([90], cand))  # a new episode without reset(): start over
    assert sel.tsdf.num_views == 1
    obs["candidate_mask"][[3, 4]] = 0  # the best two are masked: never chosen, NaN scores
    sel.reset()
    i = sel.select(obs)
    assert obs["candidate_mask"][i] == 1 and np.isnan(sel.last_scores[[3, 4]]).all()


def test_breyer_centres_on_the_candidates_when_the_target_is_unseen():
    view = render_scene(_around(0), K256, spheres=())  # no target in the image
    centre = np.array([0.02, -0.01, 0.03])
    poses = [_around(a, centre=centre) for a in (0, 60, 120, 200)]
    sel = BreyerSelector()
    assert np.isfinite(sel.score(_observation([view], poses, centre=centre))).all()
    assert sel.last_info["centre_source"] == "candidate centre"
    assert np.array_equal(sel.last_info["centre"], centre)  # the observation's candidate_centre, as it is


def test_breyer_scores_128_candidates():
    views = [render_scene(_around(a), K256) for a in (0, 25)]
    obs = _observation(views, list(candidate_view_poses(CENTRE, ProtocolConfig(), np.random.default_rng(0))))
    sel = BreyerSelector()
    sel.score(obs)  # fuses the views
    scores = sel.score(obs)  # (its speed is measured by benchmarks/speed/views.py, not here)
    assert scores.shape == (128,) and np.isfinite(scores).all() and scores.max() > 0


# ------------------------------------------------------------------------------------------------ FisherRF
def test_fisherrf_prefers_the_hidden_side_on_the_map_and_on_the_target():
    from policies.views.fisherrf import FisherRFSelector

    cand = [0, 10, 160, 180, 200]
    obs = _sphere_observation([0, 20], cand)
    sel = FisherRFSelector()
    s = dict(zip(cand, sel.score(obs)))
    assert set(sel.last_timings) == {"map_update", "fisher", "gain"}
    assert len(sel.mapper.views) == 2
    assert min(s[160], s[180], s[200]) > 1.5 * max(s[0], s[10]), s
    sel.config = type(sel.config)(region="target")  # same map (no new view): only the target's Gaussians
    t = dict(zip(cand, sel.score(obs)))
    assert len(sel.mapper.views) == 2 and sel.last_region == "target"
    assert min(t[160], t[180], t[200]) > 1.5 * max(t[0], t[10]), t
    assert all(0 < t[a] < s[a] for a in cand)
    obs["candidate_mask"][[2, 3, 4]] = 0
    assert sel.select(obs) in (0, 1) and np.isnan(sel.last_scores[2:]).all()


def test_fisherrf_target_region_falls_back_to_the_map_without_target_gaussians():
    from policies.perception.gaussian_map.config import MapConfig, TrainConfig
    from policies.views.fisherrf import FisherRFSelector

    view = render_scene(_around(0), K256, spheres=())
    sel = FisherRFSelector(region="target", map=MapConfig(train=TrainConfig(steps_per_view=5)))
    scores = sel.score(_observation([view], [_around(a) for a in (0, 90)]))
    assert np.isfinite(scores).all() and sel.last_region == "map (no target Gaussians)"
    with pytest.raises(ValueError, match="region must be one of"):
        FisherRFSelector(region="everything")


# ------------------------------------------------------------------------------------------------ real env
def _run_episode(selector: ViewSelector, seed: int = 0, grasp_policy=None) -> dict:
    from policies.grasping.antipodal import AntipodalGraspPolicy

    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=3, view_budget=2)
    try:
        obs, _ = env.reset(seed=seed)
        selector.reset(seed=seed)
        chosen = []
        while obs["views_left"] > 0 and obs["candidate_mask"].any():
            i = selector.select(obs)
            assert obs["candidate_mask"][i] == 1, (i, "not available")
            assert np.isfinite(selector.last_scores[i]) and selector.last_timings
            chosen.append(i)
            obs, _, terminated, _, info = env.step((0, i))
            assert info.get("view_taken"), info
            assert not terminated
        assert len(chosen) == 2 and obs["views_taken"] == 4
        grasp_policy = grasp_policy or AntipodalGraspPolicy()
        grasps = grasp_policy(views_from_observation(obs), max_grasps=env.unwrapped.max_grasps, seed=seed)
        obs, _, terminated, _, info = env.step((1, grasps))
        assert terminated and info["outcome"] in {o.value for o in Outcome}
        return info
    finally:
        env.close()


def test_breyer_runs_a_full_episode():
    _run_episode(make_selector("breyer"))


@pytest.mark.slow
def test_fisherrf_runs_a_full_episode():
    _run_episode(make_selector("fisherrf"))


# ------------------------------------------------------------------------------------------------ ActiveGrasp
def test_activegrasp_eq9_prefers_the_hidden_side_with_the_shipped_model():
    """The printed Eq. 9 with the shipped grasp model on a map of the synthetic sphere seen from one side: the
    candidates that see its hidden side bring more information than those that re-see the seen side."""
    from policies.views.activegrasp import ActiveGraspEq9Selector

    cand = [0, 10, 160, 180, 200]
    obs = _sphere_observation([0, 20], cand)
    sel = ActiveGraspEq9Selector()
    sel.reset(seed=0)
    s = dict(zip(cand, sel.score(obs)))
    assert set(sel.last_timings) == {"map_update", "grasp_sampling", "grad_eta", "fisher", "gain"}
    assert 0.0 < sel.last_info["mean_p_success"] < 1.0 and sel.last_info["eta"] > 0
    assert all(np.isfinite(v) and v > 0 for v in s.values()), s
    # the hidden side ranks first (the margin is smaller than FisherRF's: lambda weights every parameter alike,
    # and re-seeing the seen side still shrinks the variance of its weakly constrained ones)
    assert min(s[160], s[180], s[200]) > max(s[0], s[10]), s
    again = ActiveGraspEq9Selector(model=sel.model)
    again.reset(seed=0)
    assert np.array_equal(again.score(_sphere_observation([0, 20], cand)), np.array(list(s.values())))  # seeded: same scores


def test_activegrasp_default_is_the_run_form_and_reports_its_noise():
    """The default ``activegrasp`` (the authors' run form, unbiased half-batch grad_eta^2) scores the sphere's
    candidates finitely, reproducibly for a seed, and reports the half-batch cosine. Its scores may be negative:
    the unbiased estimate of a square is, where sampling noise dominates (on this map it does; see
    docs/view_selectors.md, "Sampling noise")."""
    from policies.views.activegrasp import ActiveGraspSelector
    from policies.views.grasp_information import GainConfig

    cand = [0, 10, 160, 180, 200]
    sel = ActiveGraspSelector(threads=1)
    assert sel.config.gain == GainConfig.reference()
    sel.reset(seed=0)
    s = sel.score(_sphere_observation([0, 20], cand))
    assert np.isfinite(s).all() and -1.0 <= sel.last_info["half_cosine"] <= 1.0
    again = ActiveGraspSelector(model=sel.model, threads=1)
    again.reset(seed=0)
    assert np.array_equal(again.score(_sphere_observation([0, 20], cand)), s)


def test_activegrasp_entropy_is_of_the_p_s_its_grasp_policy_reports():
    """A checkpoint's calibrator (``ebm-v2cal``'s Platt map) maps the p_S the grasp policy reports, so the gain's
    entropy is taken through it too: the shipped map changes the scores, and a constant map leaves no uncertainty
    to reduce (grad_eta = 0, every gain 0, eta = H(0.3)) on the same sampled grasps."""
    import copy
    import dataclasses

    from policies.grasping.ebm.calibrators import Calibrator
    from policies.grasping.ebm.sampler import SamplerConfig
    from policies.grasping.registry import MODELS_DIR
    from policies.views.activegrasp import ActiveGraspSelector
    from policies.views.grasp_information import GainConfig

    cand = [0, 160, 180]
    gain = dataclasses.replace(GainConfig.reference(), sampler=SamplerConfig(num_grasps=64, levels=4))

    def run(calibrator):
        sel = ActiveGraspSelector(gain=gain, threads=1, checkpoint=str(MODELS_DIR / "ebm_v2.pt"))
        if calibrator is not None:
            sel.model = copy.deepcopy(sel.model)
            sel.model.output_calibrator = calibrator
        sel.reset(seed=0)
        return sel.score(_sphere_observation([0, 20], cand)), sel.last_info

    plain, info = run(None)
    assert np.isfinite(plain).all() and np.abs(plain).max() > 0
    mapped, info_mapped = run(Calibrator("platt", (1.3837867156741912, -1.6201228040669324)))
    assert np.isfinite(mapped).all() and not np.allclose(mapped, plain, rtol=1e-3)
    assert info_mapped["mean_p_success"] != info["mean_p_success"]
    flat, info_flat = run(Calibrator("isotonic", (0.0, 1.0, 0.3, 0.3)))
    assert np.array_equal(flat, np.zeros(len(cand)))
    h = -(0.3 * np.log(0.3) + 0.7 * np.log(0.7))
    assert abs(info_flat["mean_p_success"] - 0.3) < 1e-6 and abs(info_flat["eta"] - h) < 1e-5


@pytest.mark.slow
def test_activegrasp_and_breyer_run_full_episodes_with_the_ebm_grasp_policy():
    from policies.grasping.ebm.policy import EBMGraspPolicy
    from policies.grasping.ebm.sampler import SamplerConfig

    # the selectors are the defaults; the episode's last grasp only has to run (128 grasps, not 512, for time)
    policy = EBMGraspPolicy(sampler=SamplerConfig(num_grasps=128))
    sel = make_selector("activegrasp", model=policy.model)
    info = _run_episode(sel, seed=1, grasp_policy=policy)
    assert info["views_taken"] == 4
    _run_episode(make_selector("breyer"), seed=1, grasp_policy=policy)


def test_activegrasp_takes_a_view_when_the_target_is_unseen(ycb_dir):
    """occluded's scene 0011 hides the large marker (object 3) from the one initial view: the map has no target
    Gaussian to grasp, so there is no gain to compute. The selector scores every view 0, takes the first
    available one and says why, instead of raising (which lost the trial)."""
    from policies.views import make_selector

    root = Path(__file__).resolve().parents[1]
    env = gym.make("ActiveGrasp-YCB-v0", num_initial_views=1, view_budget=1)
    try:
        obs, info = env.reset(seed=0, options={"scene": str(root / "assets/scenes/ycb/0011.json"), "target": 3})
        assert info["target_name"] == "large_marker" and not np.asarray(obs["mask"][0]).any()
        sel = make_selector("activegrasp")
        sel.reset(seed=0)
        i = sel.select(obs)
        assert obs["candidate_mask"][i] == 1 and i == int(np.flatnonzero(obs["candidate_mask"])[0])
        assert sel.last_info == {"target_unseen": True}
    finally:
        env.close()
