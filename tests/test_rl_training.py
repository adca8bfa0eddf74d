"""``activegrasp train rl``: the env ids, the config's errors, a short real training run that resumes, and the
saved agent as a view selector through the benchmark's quick protocol."""
from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import activegrasp_env  # noqa: F401
import policies.rl  # noqa: F401  (registers the view-selection ids)
from policies.rl import ViewSelectionEnv
from policies.rl.training import RLTrainConfig, check_resume, sitting_seed, train


def _unwrap(env):
    while not isinstance(env, ViewSelectionEnv):
        env = env.env
    return env


# -- env ids and the wrapper's protocol mode -------------------------------------------------------------------
def test_view_selection_ids_make_the_wrapper():
    env = gym.make("ActiveGrasp-ViewSelection-Procedural-v0", num_objects=4, num_candidates=16, early_grasp=False,
                   grasp_policy="antipodal", image_size=32)
    try:
        w = _unwrap(env)
        assert w.image_size == 32 and w.num_candidates == 16 and not w.early_grasp
        obs, info = env.reset(seed=1)
        assert env.observation_space.contains(obs)
        m = w.action_masks()
        assert not m[16] and m[:16].any()  # no early grasp while views are left
        assert np.array_equal(w._raw["candidate_centre"], info["centroid_estimate"])  # the wrapper's frame
        assert np.array_equal(w.encoder.centroid, info["centroid_estimate"])
        for _ in range(w.view_budget):
            obs, *_ = env.step(int(np.flatnonzero(w.action_masks())[0]))
        assert w.action_masks().tolist() == [False] * 16 + [True]  # budget spent: only the grasp
    finally:
        env.close()


def test_sb3_make_vec_env_takes_the_id():
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("ActiveGrasp-ViewSelection-Procedural-v0", n_envs=1,
                        env_kwargs=dict(num_objects=4, num_candidates=16))
    try:
        assert venv.action_space.n == 17
    finally:
        venv.close()


def test_config_errors_name_the_allowed_values():
    with pytest.raises(ValueError, match="did you mean 'ActiveGrasp-Procedural-v0'"):
        RLTrainConfig(env="ActiveGrasp-Procedual-v0")
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        RLTrainConfig(workers=0)
    with pytest.raises(ValueError, match=r"unknown RL config key\(s\) \['stepz'\]"):
        RLTrainConfig.from_dict({"stepz": 3})
    with pytest.raises(ValueError, match="scene_pool must be a directory path"):
        RLTrainConfig(scene_pool=3)
    with pytest.raises(ValueError, match="num_initial_views must be 1 or 2"):
        RLTrainConfig(num_initial_views=3)


def test_training_env_like_occluded_draws_the_training_protocols_pairs():
    """``--scene-pool assets/scenes/pool/procedural/occluded.json --num-initial-views 1 --view-budget 1``: the
    training env of issue 33, occluded's views on the (scene, target) pairs of the training protocol."""
    from pathlib import Path

    from policies.rl.view_selection import make_view_selection_env

    pool = Path(__file__).resolve().parents[1] / "assets/scenes/pool/procedural/occluded.json"
    cfg = RLTrainConfig(scene_pool=str(pool), num_initial_views=1, view_budget=1)
    pairs = {(e["seed"], e["target"]) for e in json.loads(pool.read_text())["scenes"]}
    env = make_view_selection_env(**cfg.env_kwargs())
    try:
        obs, info = env.reset(seed=3)
        assert obs["view_valid"].tolist() == [1.0, 0.0] and int(obs["views_left"]) == 1  # 1 initial view, 1 to choose
        assert (info["scene"]["seed"], info["target_name"]) in pairs and info["scene_source"] == "pool"
    finally:
        env.close()


def test_a_training_run_keeps_where_its_initial_view_is():
    """``--initial-eye 0.25 -0.4 0.15`` (sideview's eye): kept in config.json, given to the env, validated as the
    env validates it; a run without it writes no such key (older runs resume unchanged)."""
    cfg = RLTrainConfig(num_initial_views=1, view_budget=1, initial_eyes=[[0.25, -0.4, 0.15]])
    assert cfg.env_kwargs()["initial_eyes"] == ((0.25, -0.4, 0.15),)
    assert RLTrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert "initial_eyes" not in RLTrainConfig().to_dict() and "initial_eyes" not in RLTrainConfig().env_kwargs()
    with pytest.raises(ValueError, match=r"initial_eyes must be 1 camera position\(s\)"):
        RLTrainConfig(num_initial_views=1, initial_eyes=[[0.25, -0.4]])
    with pytest.raises(ValueError, match=r"'initial_eyes'"):
        check_resume(RLTrainConfig(num_initial_views=1, view_budget=1), cfg)


def test_resume_may_change_steps_and_workers_only():
    saved = RLTrainConfig(steps=100, workers=2, seed=1)
    check_resume(saved, RLTrainConfig(steps=400, workers=1, seed=1))  # no error
    with pytest.raises(ValueError, match=r"'seed': \(1, 2\).*only --steps and --workers may change"):
        check_resume(saved, RLTrainConfig(steps=100, workers=2, seed=2), "runs/x")


def test_sitting_seeds_are_fresh_and_reproducible():
    assert sitting_seed(5, 0) == 5  # the first sitting keeps the run's seed
    later = [sitting_seed(5, n) for n in (64, 128, 4096)]
    assert len(set(later + [5])) == 4 and later == [sitting_seed(5, n) for n in (64, 128, 4096)]
    assert all(0 <= s < 2**31 - 1 for s in later) and sitting_seed(6, 64) != later[0]


def test_missing_agent_is_a_clear_error(tmp_path):
    from policies.views import make_selector

    with pytest.raises(FileNotFoundError, match="agent.zip not found"):
        make_selector(f"rl:{tmp_path}")


# -- a real run ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """8 steps, then resumed to 16 (one in-process worker; the procedural env with 4 objects, the protocol's
    2 initial + 2 active views), on a pool of 4 scenes written first (a reset from a file skips the generation)."""
    from benchmarks.make_scenes import main as make_scenes

    pool = tmp_path_factory.mktemp("pool")
    make_scenes(["--object-set", "procedural", "--count", "4", "--first-seed", "1000", "--num-objects", "4",
                 "--out", str(pool)])
    run = tmp_path_factory.mktemp("rl") / "run"
    cfg = RLTrainConfig(steps=8, workers=1, n_steps=8, batch_size=8, n_epochs=2, seed=3, checkpoint_every=8,
                        num_objects=4, scene_pool=str(pool))
    first = train(cfg, run, progress=False)
    second = train(dataclasses.replace(cfg, steps=16), run, progress=False)
    return run, first, second


@pytest.mark.slow
def test_training_writes_checkpoints_logs_and_resumes(trained):
    run, first, second = trained
    assert first["num_timesteps"] == 8 and second["num_timesteps"] == 16 and second["steps_this_sitting"] == 8
    meta = json.loads((run / "agent.json").read_text())
    assert meta["num_timesteps"] == 16 and meta["train_wall_s"] >= second["wall_s_this_sitting"]
    assert (run / "checkpoints" / "agent_8.zip").is_file() and (run / "progress.csv").is_file()
    assert (run / "progress_resume8.csv").is_file()  # the resume did not truncate the first sitting's progress.csv
    assert "time/total_timesteps" in (run / "progress.csv").read_text().splitlines()[0]
    assert len(list(run.glob("monitor*.csv"))) == 2  # one per sitting; the curve reads both
    from policies.rl.curve import episodes, plot

    ep = episodes(run)
    assert len(ep) >= 16 // 3 - 2 and set(np.unique(ep[:, 1])) <= {0.0, 1.0}
    assert plot(run).stat().st_size > 1000
    from policies.rl.curve import format_sittings, sittings

    sit = sittings(run)
    assert [(r["workers"], r["start_steps"]) for r in sit] == [(1, 0), (1, 8)]
    assert sum(r["steps"] for r in sit) == int(ep[-1, 0]) and all(r["steps_per_s"] > 0 for r in sit)
    assert "| 2 (" in format_sittings(sit)
    with pytest.raises(ValueError, match="started with other settings"):
        train(RLTrainConfig(steps=300, workers=1, n_steps=64, seed=3), run, progress=False)
    sittings = [json.loads(line) for line in (run / "sittings.jsonl").read_text().splitlines()]
    assert [(s["start_steps"], s["target_steps"], s["workers"]) for s in sittings] == [(0, 8, 1), (8, 16, 1)]
    assert sittings[0]["seed"] == 3 and sittings[1]["seed"] == sitting_seed(3, 8) != 3
    assert RLTrainConfig.from_dict(json.loads((run / "config.json").read_text())).env_kwargs()["scene_source"] == "pool"


@pytest.mark.slow
def test_trained_agent_runs_through_the_quick_protocol(trained, tmp_path):
    from benchmarks.runner import run as run_protocol

    run, _, _ = trained
    s = run_protocol("quick", [f"rl:{run}+antipodal"], tmp_path, workers=0, progress=False, limit=2)
    assert s.ran == 2
    assert all(r["outcome"] in ("success", "drop", "fail", "invalid") for r in s.records), [r.get("error") for r in s.records]
    assert all(len(r["views"]) == 2 for r in s.records)  # the whole view budget, as in training


@pytest.mark.slow
def test_selector_is_deterministic_and_checks_the_protocol(trained):
    from policies.views import make_selector

    run, _, _ = trained
    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=10)
    try:
        picks = []
        for _ in range(2):
            sel = make_selector(f"rl:{run}")
            sel.reset(seed=0)
            obs, _ = env.reset(seed=5)
            i = sel.select(obs)
            assert obs["candidate_mask"][i] == 1 and np.isfinite(sel.last_scores[i])
            assert np.isnan(sel.last_scores[obs["candidate_mask"] == 0]).all()
            picks.append((i, np.nan_to_num(sel.last_scores).tobytes()))
        assert picks[0] == picks[1]
    finally:
        env.close()
    env3 = gym.make("ActiveGrasp-Procedural-v0", num_objects=10, view_budget=3)
    try:
        obs, _ = env3.reset(seed=5)
        with pytest.raises(ValueError, match="view budget of 2"):
            make_selector(f"rl:{run}").select(obs)
    finally:
        env3.close()


def test_corrupt_agent_is_a_clear_error(tmp_path):
    from policies.rl.training import AGENT_FORMAT
    from policies.views.rl import RLViewSelector

    (tmp_path / "agent.zip").write_bytes(b"not a zip")
    (tmp_path / "agent.json").write_text(json.dumps({"format": AGENT_FORMAT, "config": RLTrainConfig().to_dict(),
                                                     "num_candidates": 128, "num_slots": 4,
                                                     "channels": ["rgb", "depth", "mask"], "depth_range": [0.1, 1.2]}))
    with pytest.raises(ValueError, match="could not load the agent's policy"):
        RLViewSelector(tmp_path)
    (tmp_path / "agent.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        RLViewSelector(tmp_path)


def test_shipped_agent_runs_with_fewer_view_slots_padded():
    """oneview / occluded give 1 + 1 view slots; the shipped agent was trained with 2 + 2: its observation is padded
    with empty slots (and it says so); an observation with more slots than the agent's is an error."""
    from policies.rl.view_selection import pad_view_slots
    from policies.views import make_selector

    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=4, num_initial_views=1, view_budget=1)
    try:
        obs, _ = env.reset(seed=3)
        sel = make_selector("rl:rl_main")
        sel.reset(seed=0)
        with pytest.warns(RuntimeWarning, match="padding with empty slots"):
            i = sel.select(obs)
        assert obs["candidate_mask"][i] == 1 and np.isfinite(sel.last_scores[i])
        assert sel.last_info["padded_slots"] == sel.num_slots - 2 == 2
        padded = pad_view_slots(obs, 4)
        assert padded["rgb"].shape[0] == 4 and not padded["rgb"][2:].any() and not padded["view_valid"][2:].any()
        assert (padded["rgb"][:2] == obs["rgb"]).all() and padded["candidate_poses"] is obs["candidate_poses"]
        with pytest.raises(ValueError, match="more than the 1"):
            pad_view_slots(obs, 1)
        with pytest.raises(ValueError, match="5 view slots, but the agent"):
            make_selector("rl:rl_main").score(pad_view_slots(obs, 5))
    finally:
        env.close()
