"""ViewSelectionEnv: spaces, masks, invalid actions, determinism, SB3 check_env, and a short MaskablePPO run."""
from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest

import activegrasp_env  # noqa: F401  (registers the envs)
from policies.rl import ViewSelectionEnv, area_downsample, generate_scenes

K = 16


class NoGraspPolicy:
    """Gives no grasp (all NaN: the world answers Invalid at once); records its calls."""

    def __init__(self):
        self.calls = []

    def __call__(self, views, max_grasps=16, seed=None):
        self.calls.append((len(views), max_grasps, seed, [v.rgb.shape for v in views]))
        return np.full((max_grasps, 8), np.nan)


@pytest.fixture(scope="module")
def base_env():
    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=4, num_candidates=K, view_budget=2)
    yield env
    env.close()


@pytest.fixture(scope="module")
def scenes(base_env):
    return generate_scenes(base_env, 3, seed=100)


def _valid_view(w):
    m = w.action_masks()
    return int(np.flatnonzero(m[:K])[0])


# -- pure functions ------------------------------------------------------------------------------------------
def test_area_downsample_block_and_general():
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 255, (256, 256, 3))
    out = area_downsample(img, 64)
    assert out.shape == (64, 64, 3)
    np.testing.assert_allclose(out[0, 0], img[:4, :4].reshape(-1, 3).mean(axis=0))
    # non-integer factor: exact area weights preserve the mean and constants
    odd = rng.uniform(0, 1, (100, 70))
    o = area_downsample(odd, 64)
    assert o.shape == (64, 64)
    np.testing.assert_allclose(o.mean(), odd.mean(), rtol=1e-12)
    np.testing.assert_allclose(area_downsample(np.full((100, 70), 3.0), 64), 3.0)


# -- construction --------------------------------------------------------------------------------------------
def test_spaces_and_observation(base_env, scenes):
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes)
    assert w.action_space == gym.spaces.Discrete(K + 1)
    sp = w.observation_space
    assert sp["image"].shape == (64, 64, 5 * 4) and sp["image"].dtype == np.uint8
    assert sp["candidate_positions"].shape == (K * 3,) and sp["candidate_positions"].dtype == np.float32
    obs, info = w.reset(seed=0)
    assert sp.contains(obs)
    assert "scene" in info and "centroid_estimate" in info  # reset info is passed through
    img = obs["image"]
    assert img[..., :10].any() and not img[..., 10:].any()  # two initial views filled, two empty slots
    if info["centroid_source"] == "target_mask":  # the target was seen: the mask planes (4, 9) show it
        assert img[..., 4].any() or img[..., 9].any()
    assert obs["views_left"] == 2 and obs["view_valid"].tolist() == [1, 1, 0, 0]
    # candidate positions are relative to the centroid estimate: radius within the protocol's range
    r = np.linalg.norm(obs["candidate_positions"].reshape(K, 3), axis=1)
    assert np.all((r > 0.29) & (r < 0.51))
    obs, rew, term, trunc, info = w.step(_valid_view(w))
    assert sp.contains(obs) and not term and info["view_taken"]
    assert obs["image"][..., 10:15].any() and not obs["image"][..., 15:].any()
    assert obs["view_valid"].tolist() == [1, 1, 1, 0] and obs["views_left"] == 1


def test_rejects_bad_arguments(base_env):
    with pytest.raises(ValueError, match="channels"):
        ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), channels=("rgb", "normals"))
    with pytest.raises(ValueError, match="image_size"):
        ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), image_size=0)
    with pytest.raises(TypeError, match="ActiveGraspEnv"):
        ViewSelectionEnv(gym.make("CartPole-v1"), grasp_policy=NoGraspPolicy())


def test_channels_and_image_size(base_env, scenes):
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes, image_size=48, channels=("depth",))
    obs, _ = w.reset(seed=1)
    assert obs["image"].shape == (48, 48, 4) and w.observation_space.contains(obs)
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes, image_size=32, channels=("depth", "mask"))
    obs, _ = w.reset(seed=1)
    raw = base_env.unwrapped._observation()
    d = raw["depth"][0]  # 256 x 256, 0 = no return; 8 x 8 blocks
    lo, hi = w.depth_range
    for r, c in [(31, 16), (20, 5), (0, 0), (16, 16)]:
        blk = d[8 * r : 8 * r + 8, 8 * c : 8 * c + 8]
        ok = blk > 0
        want = 0 if ok.mean() < 0.5 else 1 + round(254 * (np.clip(blk[ok].mean(), lo, hi) - lo) / (hi - lo))
        assert abs(int(obs["image"][r, c, 0]) - want) <= 1, (r, c)
        m = raw["mask"][0][8 * r : 8 * r + 8, 8 * c : 8 * c + 8]
        assert abs(int(obs["image"][r, c, 1]) - 255 * m.mean()) <= 1
    assert obs["image"][31, :, 0].min() >= 1  # the bottom row sees the table


# -- masks and actions ---------------------------------------------------------------------------------------
def test_masks_budget_spent_only_grasp(base_env, scenes):
    pol = NoGraspPolicy()
    w = ViewSelectionEnv(base_env, grasp_policy=pol, scenes=scenes, strict_masks=True)
    obs, _ = w.reset(seed=2)
    m = w.action_masks()
    assert m.dtype == bool and m.shape == (K + 1,) and m[K]
    np.testing.assert_array_equal(m[:K], obs["candidate_mask"].astype(bool))
    a = _valid_view(w)
    w.step(a)
    assert not w.action_masks()[a]  # visited: never offered again
    w.step(_valid_view(w))
    m = w.action_masks()
    assert m.tolist() == [False] * K + [True]  # budget spent: only "grasp now"
    with pytest.raises(ValueError, match="budget"):
        w.step(int(np.flatnonzero(obs["candidate_mask"])[-1]))
    obs, rew, term, trunc, info = w.step(K)
    assert term and not trunc and rew == 0.0 and info["outcome"] == "invalid" and not info["masked_action"]
    assert pol.calls[-1][:3] == (4, 16, pol.calls[-1][2]) and pol.calls[-1][3][0] == (256, 256, 3)
    with pytest.raises(RuntimeError, match="reset"):
        w.step(K)


def test_masked_action_lenient(base_env, scenes):
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes, record_actions=True)
    obs, _ = w.reset(seed=2)
    blocked = np.flatnonzero(~w.action_masks()[:K])
    assert len(blocked), "this scene should have an unreachable candidate"
    obs, _, term, _, info = w.step(int(blocked[0]))  # executed as the env defines it: a rejected, spent view
    assert info["masked_action"] and "view_rejected" in info and obs["views_left"] == 1 and not term
    w.step(_valid_view(w))
    obs, _, term, _, info = w.step(0)  # budget spent: a view action grasps instead
    assert term and info["masked_action"] and info["outcome"] == "invalid"
    assert [ok for _, ok in w.action_log] == [False, True, False]


@pytest.mark.parametrize("bad", [K + 1, -1, 2.0, True, "3", (0, 1), np.array([1, 2])])
def test_invalid_action_raises(base_env, scenes, bad):
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes)
    w.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        w.step(bad)


def test_numpy_integer_actions(base_env, scenes):
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes)
    w.reset(seed=0)
    a = _valid_view(w)
    _, _, _, _, info = w.step(np.int64(a))
    assert info["action"] == a
    _, _, term, _, _ = w.step(np.array([K]))  # SB3 passes a length-1 array per env
    assert term


# -- determinism and scenes ----------------------------------------------------------------------------------
def _rollout(w, seed):
    obs, info = w.reset(seed=seed)
    out = [obs]
    for _ in range(2):
        obs, rew, *_ = w.step(_valid_view(w))
        out.append(obs)
    obs, rew, term, _, info = w.step(K)
    out.append(obs)
    return out


def test_determinism_with_seed(base_env, scenes):
    pol = NoGraspPolicy()
    w = ViewSelectionEnv(base_env, grasp_policy=pol, scenes=scenes)
    a = _rollout(w, 7)
    seed_a = pol.calls[-1][2]
    b = _rollout(w, 7)
    assert pol.calls[-1][2] == seed_a  # the grasp policy gets the same seed
    for oa, ob in zip(a, b):
        assert oa.keys() == ob.keys()
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
    c = _rollout(w, 8)
    assert any(not np.array_equal(x["candidate_positions"], y["candidate_positions"]) for x, y in zip(a, c))


def test_scenes_cycle_seeded(base_env, scenes):
    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=list(scenes))

    def order(seed, n=6):
        names = []
        for i in range(n):
            _, info = w.reset(seed=seed if i == 0 else None)
            names.append(info["scene"]["seed"])
        return names

    o1, o2 = order(5), order(5)
    assert o1 == o2
    seeds = sorted(s["seed"] for s in scenes)
    assert sorted(o1[:3]) == seeds and sorted(o1[3:]) == seeds  # each pass visits every scene once
    # an explicit scene option overrides the cycle
    _, info = w.reset(options={"scene": scenes[1]})
    assert info["scene"]["seed"] == scenes[1]["seed"]


# -- reward and info passthrough with the default (antipodal) grasp policy ------------------------------------
def test_default_policy_reward_passthrough(scenes):
    from policies.grasping.antipodal import AntipodalGraspPolicy

    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=4, num_candidates=K, view_budget=1, view_cost=0.05)
    try:
        w = ViewSelectionEnv(env, scenes=scenes)
        assert isinstance(w.grasp_policy, AntipodalGraspPolicy)
        w.reset(seed=0)
        _, r_view, *_ = w.step(_valid_view(w))
        assert r_view == pytest.approx(-0.05)
        _, r, term, _, info = w.step(K)
        assert term and info["outcome"] in {"success", "drop", "fail", "invalid"}
        assert r == (1.0 if info["outcome"] == "success" else 0.0) and info["is_success"] == (r == 1.0)
        assert 0 <= info["num_grasps_given"] <= 16 and info["views_taken"] == 3
    finally:
        env.close()


# -- stable-baselines3 -----------------------------------------------------------------------------------------
def test_sb3_check_env(base_env, scenes):
    from stable_baselines3.common.env_checker import check_env

    w = ViewSelectionEnv(base_env, grasp_policy=NoGraspPolicy(), scenes=scenes)
    with _no_warnings():
        check_env(w, warn=True)


class _no_warnings:
    """Context manager: fail on any warning emitted inside (check_env reports SB3 incompatibilities as warnings)."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings(record=True)
        self._log = self._cm.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._cm.__exit__(*exc)
        msgs = [str(w.message) for w in self._log if "pybullet" not in str(w.message)]
        assert not msgs, f"check_env warned: {msgs}"
        return False


@pytest.mark.slow
def test_maskable_ppo_trains(tmp_path):
    """16 MaskablePPO steps (one rollout and update) on fixed procedural scenes; every action it sent was allowed (the few-hundred-step
    run of ``activegrasp train rl`` itself is in tests/test_rl_training.py)."""
    import torch
    from sb3_contrib import MaskablePPO

    torch.set_num_threads(1)
    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=4, num_candidates=K, view_budget=4)
    try:
        w = ViewSelectionEnv(env, scenes=generate_scenes(env, 2, seed=0), record_actions=True)
        model = MaskablePPO(
            "MultiInputPolicy", w, n_steps=16, batch_size=16, n_epochs=2, seed=0, verbose=0,
            policy_kwargs=dict(net_arch=[64], features_extractor_kwargs=dict(cnn_output_dim=64)),
        )
        from stable_baselines3.common.logger import configure

        logger = configure(str(tmp_path), ["csv"])  # SB3's default logger leaves a folder in /tmp
        model.set_logger(logger)
        t0 = time.perf_counter()
        model.learn(total_timesteps=16)
        logger.close()
        elapsed = time.perf_counter() - t0
        assert model.num_timesteps == 16
        assert len(w.action_log) == 16
        masked = [a for a, ok in w.action_log if not ok]
        assert not masked, f"MaskablePPO sent masked actions {masked}"
        grasps = sum(a == K for a, _ in w.action_log)
        assert grasps >= 16 // 5  # episodes end: at most budget + 1 = 5 steps each
        print(f"\nMaskablePPO: 16 steps in {elapsed:.1f} s ({16 / elapsed:.2f} steps/s), {grasps} episodes")
    finally:
        env.close()
