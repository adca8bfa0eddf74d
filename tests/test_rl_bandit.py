"""The one-decision bandit (policies.rl.bandit): it learns a view choice from recorded rewards, and what it writes is
an ordinary RL run (``rl:RUN`` selects with it; ``train rl`` can load its tensors to fine-tune)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from policies.rl.bandit import BanditConfig, BanditSample, fit_bandit, split_groups
from policies.rl.training import RLTrainConfig
from policies.rl.view_selection import observation_space

K, SLOTS, SIZE = 16, 2, 16
CFG = RLTrainConfig(num_initial_views=1, view_budget=1, image_size=SIZE, cnn_dim=16, mlp_dim=32, net_arch=(32,))


def _samples(n: int, seed: int) -> list[BanditSample]:
    """Trials whose best view is the highest of the candidates the table offers (success 0.9 against 0.2): what an
    agent can learn from the candidates' places, and a random choice cannot. The env's candidates lie on one cap
    around the target (the same place for a candidate index in every trial, up to the target's estimate), so the
    positions here are one pattern, shaken a little."""
    space = observation_space(K, SLOTS, 1, SIZE, ("rgb", "depth", "mask"))
    rng = np.random.default_rng(seed)
    cap = np.random.default_rng(99).uniform(-0.3, 0.3, (K, 3)).astype(np.float32)
    out = []
    for i in range(n):
        pos = cap + rng.normal(0, 0.005, (K, 3)).astype(np.float32)
        offered = np.sort(rng.choice(K, 6, replace=False))
        obs = {"image": rng.integers(0, 255, space["image"].shape, dtype=np.uint8),
               "candidate_positions": pos.reshape(-1), "candidate_mask": np.ones(K, np.float32),
               "view_positions": np.zeros(SLOTS * 3, np.float32), "view_valid": np.array([1, 0], np.float32),
               "views_left": 1}
        best = offered[np.argmax(pos[offered, 2])]
        rewards = np.where(offered == best, 0.9, 0.2).astype(np.float32)
        out.append(BanditSample(obs, offered, rewards, f"scene{i // 2}"))
    return out


def test_the_split_keeps_scenes_apart_and_is_seeded():
    groups = [f"s{i // 3}" for i in range(30)]
    val = split_groups(groups, 0.25, 0)
    assert len(val) == 2 or len(val) == 3
    assert val == split_groups(groups, 0.25, 0) and val != split_groups(groups, 0.25, 1)
    assert split_groups(groups, 0.0, 0) == set()
    assert len(split_groups(["a", "b"], 0.9, 0)) == 1  # never every scene


def test_the_bandit_learns_the_rewarded_view_and_writes_a_run_that_selects(tmp_path):
    samples = _samples(120, 0)
    summary = fit_bandit(samples, tmp_path / "run", CFG, BanditConfig(epochs=30, learning_rate=1e-3, seed=0),
                         num_candidates=K, num_slots=SLOTS, progress=False)
    val = summary["val"]
    assert val["n"] > 20 and abs(val["random"] - (0.9 + 5 * 0.2) / 6) < 1e-6
    # a random table candidate scores 0.317, the best 0.9: the fitted choice must be far above random
    assert val["greedy"] > val["random"] + 0.25, summary
    curve = json.loads((tmp_path / "run" / "bandit_curve.json").read_text())
    assert len(curve) == 30 and curve[-1]["val"]["greedy"] > curve[0]["val"]["greedy"]
    meta = json.loads((tmp_path / "run" / "agent.json").read_text())
    assert meta["num_timesteps"] == 0 and meta["bandit"]["config"]["epochs"] == 30

    from policies.rl.bandit import plot_curve
    from policies.views.rl import RLViewSelector

    assert plot_curve(tmp_path / "run").stat().st_size > 1000
    sel = RLViewSelector(tmp_path / "run")  # what rl:RUN loads: its choices score what the fit reported
    from policies.rl.bandit import _evaluate, split_groups as split

    held = split([x.group for x in samples], 0.25, 0)
    assert _evaluate(sel.policy, [x for x in samples if x.group in held], K) == val


def test_train_rl_can_load_the_bandits_tensors(tmp_path):
    """``train rl --out RUN`` resumes with ``set_parameters(exact_match=True)``: the bandit's zip must hold the
    policy and its optimiser under the names MaskablePPO saves."""
    import gymnasium as gym
    from sb3_contrib import MaskablePPO

    from policies.rl.training import build_model

    fit_bandit(_samples(8, 1), tmp_path / "run", CFG, BanditConfig(epochs=1, val_fraction=0.0), num_candidates=K,
               num_slots=SLOTS, progress=False)

    class Spaces(gym.Env):  # only the spaces: MaskablePPO needs them to build, and this test never steps
        observation_space = observation_space(K, SLOTS, 1, SIZE, ("rgb", "depth", "mask"))
        action_space = gym.spaces.Discrete(K + 1)

    from stable_baselines3.common.vec_env import DummyVecEnv

    model = build_model(CFG, DummyVecEnv([Spaces]))
    assert isinstance(model, MaskablePPO)
    model.set_parameters(str(tmp_path / "run" / "agent.zip"), exact_match=True, device="cpu")


def test_bad_samples_are_refused(tmp_path):
    s = _samples(2, 2)
    bad = BanditSample(s[0].observation, np.array([K + 3]), np.array([1.0], np.float32), "x")
    with pytest.raises(ValueError, match="outside 0..15"):
        fit_bandit([bad], tmp_path, CFG, num_candidates=K, num_slots=SLOTS, progress=False)
    with pytest.raises(ValueError, match="no samples"):
        fit_bandit([], tmp_path, CFG, num_candidates=K, num_slots=SLOTS, progress=False)
    with pytest.raises(ValueError, match="val_fraction must be in"):
        BanditConfig(val_fraction=1.0)
