"""Bad input never corrupts an episode: every public entry refuses what it cannot take with a ValueError that
names the argument and what is allowed, and after the refusal the env is either unchanged and usable (a bad
action) or refuses to step until a reset succeeds (a bad reset). A fuzz test throws random actions and reset
options at both envs."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from activegrasp_env.actions import GRASP_HIGH, GRASP_LOW, GraspRows
from activegrasp_env.env import ActiveGraspEnv
from activegrasp_env.observation import views_from_observation
from activegrasp_env.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
K = 16  # candidates: small, so resets are quick
ROW = np.array([0.5, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0, 0.04])  # a grasp row inside the bounds


@pytest.fixture(scope="module")
def env():
    # a budget of 12 views, so the bad actions below (each followed by a view) need a reset only every 12th
    e = ActiveGraspEnv(num_candidates=K, view_budget=12)
    yield e
    e.close()


def _state(env):
    o = env._observation()
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in o.items()}


def _same(a, b) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


BAD_ACTIONS = [
    ((0.7, 3), "action kind .* must be an integer .* got 0.7"),
    (("0", 3), "action kind .* must be an integer .* got '0'"),
    ((True, 3), "action kind .* must be an integer .* got True"),
    (("a", 3), "action kind .* must be an integer .* got 'a'"),
    ((None, 3), "action kind .* must be an integer .* got None"),
    ((2, 3), r"action kind must be 0 \(view\) or 1 \(grasp\), got 2"),
    ((0, 1, 2), r"\(kind, value\) with 2 entries, got 3"),
    ([3], r"a bare array or list is a grasp list of shape \(N, 8\), got \[3\]; for a view pass the index"),
    ((0, 1.0), r"view index \(an integer in \[0, 15\]\) must be an integer .* got 1.0"),
    ((0, "3"), r"view index .* must be an integer .* got '3'"),
    ((0, np.float64(2)), r"view index .* must be an integer"),
    ((0, -1), r"view index -1 out of range: valid indices are \[0, 15\]"),
    ((0, K), r"view index 16 out of range: valid indices are \[0, 15\]"),
    (K + 5, r"view index 21 out of range"),
    (3.0, r"unsupported action 3.0 \(float\): use \(0, view_index\)"),
    ("view", r"unsupported action 'view' \(str\)"),
    (None, r"unsupported action None"),
    ({"kind": 0}, r"unsupported action .* \(dict\)"),
    ((1, "abc"), r"grasps must be a numeric \(N, 8\) array, got str"),
    ((1, {"x": 1}), r"grasps must be a numeric \(N, 8\) array, got dict"),
    ((1, None), r"grasps must be a numeric \(N, 8\) array, got NoneType"),
    ((1, [[1.0] * 8, [1.0] * 7]), r"grasps must be a numeric \(N, 8\) array of equal-length rows"),
    ((1, [["a"] * 8]), r"grasps must be a numeric \(N, 8\) array of equal-length rows"),
    ((1, np.zeros((2, 7))), r"grasps must be an \(N, 8\) array with columns .* got shape \(2, 7\)"),
    ((1, np.zeros((17, 8))), r"grasps has 17 rows but max_grasps=16"),
    ((1, np.r_[ROW[:3], np.nan, ROW[4:]]), r"grasp row 0 mixes NaN/inf with numbers"),
    ((1, np.r_[ROW[:7], np.inf]), r"grasp row 0 mixes NaN/inf with numbers"),
    ((1, np.r_[ROW[:7], 0.2]), r"grasp row 0: width = 0.2 is outside \[0.0, 0.08\]"),
    ((1, np.vstack([ROW, np.r_[5.0, ROW[1:]]])), r"grasp row 1: x = 5 is outside \[-1.0, 1.5\]"),
]


@pytest.mark.parametrize("action,message", BAD_ACTIONS, ids=[repr(a)[:40] for a, _ in BAD_ACTIONS])
def test_a_bad_action_is_refused_by_name_and_changes_nothing(env, action, message):
    if env._needs_reset or env._done or env._obs["views_left"] == 0:
        env.reset(seed=0)
    before = _state(env)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    assert _same(before, _state(env))  # unchanged ...
    obs, *_ = env.step(np.int64(int(np.flatnonzero(before["candidate_mask"])[0])))  # ... and usable
    assert obs["views_left"] == before["views_left"] - 1


def test_integer_kinds_and_indices_of_every_documented_form_are_accepted(env):
    for kind, index in [(0, 1), (np.int64(0), np.int32(2)), (np.array(0), np.array([3])), ([0], (4,))]:
        env.reset(seed=0)
        obs, _, _, _, info = env.step((kind, index))
        assert info["view_index"] == int(np.asarray(index).reshape(-1)[0])


def _scene_file(tmp_path, content) -> str:
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(content))
    return str(p)


BAD_RESETS = [
    (lambda t: {"target": 99}, r"reset option 'target': index 99 out of range \[0, 9\]"),
    (lambda t: {"target": -1}, r"reset option 'target': index -1 out of range"),
    (lambda t: {"target": None}, r"reset option 'target' \(an object index in \[0, 9\] or an object name\) must be an integer"),
    (lambda t: {"target": 1.5}, r"reset option 'target' .* must be an integer .* got 1.5"),
    (lambda t: {"target": True}, r"reset option 'target' .* must be an integer .* got True"),
    (lambda t: {"target": "no_such_object", "scene": Scene.load(ROOT / "assets/scenes/procedural/0000.json")},
     r"reset option 'target': 'no_such_object' is not in the scene; objects: \["),
    (lambda t: {"scene": 123}, r"reset option 'scene' must be a Scene, a scene dict or the path of a scene JSON file, got int"),
    (lambda t: {"scene": [1, 2]}, r"reset option 'scene' must be .* got list"),
    (lambda t: {"scene": None}, r"reset option 'scene' is None"),
    (lambda t: {"scene": "/no/such/scene.json"}, r"reset option 'scene': no scene file '/no/such/scene.json'"),
    (lambda t: {"scene": _scene_file(t, [1, 2])}, r"reset option 'scene': .*scene.json: a scene description is a JSON object"),
    (lambda t: {"scene": {"format": 1, "objects": []}}, r"reset option 'scene': malformed scene description"),
    (lambda t: {"scene": {**Scene.load(ROOT / "assets/scenes/procedural/0000.json").to_dict(), "object_set": "ycb"}},
     r"reset option 'scene' uses object set 'ycb', the env 'procedural'"),
    (lambda t: "abc", r"reset options must be a dict or None, got str; allowed keys: \['scene', 'target'\]"),
    (lambda t: {"targte": 1}, r"unknown reset option\(s\) \['targte'\]; allowed: 'scene'"),
]


@pytest.mark.parametrize("make,message", BAD_RESETS, ids=[m for _, m in BAD_RESETS])
def test_a_bad_reset_is_refused_by_name_and_leaves_no_episode(env, make, message, tmp_path):
    if env._needs_reset or env._done:  # an episode in progress (the previous case ends with a fresh one)
        env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=1, options=make(tmp_path))
    for action in [(0, 1), (1, ROW[None])]:  # neither a view nor a grasp of a half-made episode
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(action)
    obs, _ = env.reset(seed=0)
    assert obs["views_taken"] == 2


def test_the_grasp_space_holds_what_the_policies_return_and_only_valid_actions():
    from policies.grasping.registry import make_grasp_policy

    env = ActiveGraspEnv(num_candidates=K)
    try:
        space = env.action_space
        padded = np.full((16, 8), np.nan)
        padded[0] = ROW
        assert space.contains((1, padded)) and space.contains((1, np.full((16, 8), np.nan)))
        assert not space.contains((1, padded[:3]))  # the space's shape is (16, 8); step also takes fewer rows
        bad = padded.copy()
        bad[0, 2] = np.nan  # a row mixing NaN and numbers
        assert not space.contains((1, bad))
        bad = padded.copy()
        bad[0, 7] = 0.5
        assert not space.contains((1, bad))
        from policies.grasping.ebm.policy import EBMGraspPolicy
        from policies.grasping.ebm.sampler import SamplerConfig
        from policies.grasping.registry import GRASP_POLICIES, available_grasp_policies, grasp_policy_class

        views = {seed: views_from_observation(env.reset(seed=seed)[0]) for seed in (0, 1)}
        forms = set()
        for name in available_grasp_policies():  # every shipped policy is built; two scenes for the benchmark's two
            # the rows' form does not depend on how long the sampler runs: 64 grasps and 6 Langevin steps, not 512 and 45
            small = ({"sampler": SamplerConfig(num_grasps=64, levels=4, steps_per_level=1, refine_steps=1)}
                     if issubclass(grasp_policy_class(name), EBMGraspPolicy) else {})
            policy = make_grasp_policy(name, **small)
            # entries that differ only in their checkpoint make their rows by the same code: one of each form runs
            entry = GRASP_POLICIES.entries[name]
            form = (str(entry.cls), repr(sorted((k, v) for k, v in entry.kwargs.items() if k != "checkpoint")))
            if form in forms:
                continue
            forms.add(form)
            for seed in ((0, 1) if name in ("antipodal", "ebm-centred") else (0,)):
                rows = policy(views[seed], max_grasps=env.max_grasps, seed=seed)
                assert space.contains((1, rows)), (name, seed, rows)
        assert len(forms) >= 5  # antipodal, ebm, ebm-centred, ebm-cone, ebm-v2-robust at least
        space.seed(0)
        kinds = set()
        for _ in range(200):  # every sample is an action the env takes
            a = space.sample()
            kinds.add(a[0])
            assert space.contains(a)
            kind, value = env._parse_action(a)
            if kind == 1:
                assert value.shape == (16, 8) and GraspRows(16).contains(value)
        assert kinds == {0, 1}
    finally:
        env.close()


def test_grasp_rows_sample_pads_and_stays_in_bounds():
    space = GraspRows(8, seed=0)
    counts = set()
    for _ in range(300):
        x = space.sample()
        real = ~np.isnan(x).all(axis=1)
        counts.add(int(real.sum()))
        assert ((x[real] >= GRASP_LOW) & (x[real] <= GRASP_HIGH)).all() and space.contains(x)
    assert counts == set(range(9))


def test_scene_pool_given_but_unusable_is_an_error_naming_it(tmp_path):
    empty = tmp_path / "empty_pool"
    empty.mkdir()
    with pytest.raises(ValueError, match=f"scene pool '{empty}' cannot be used: no scene pool at"):
        ActiveGraspEnv(scene_pool=empty)
    (empty / "index.json").write_text(json.dumps({"object_set": "procedural", "num_objects": 10, "scenes": []}))
    with pytest.raises(ValueError, match="the pool holds no scenes"):
        ActiveGraspEnv(scene_pool=empty)
    env = ActiveGraspEnv(scene_source="auto", num_objects=4)  # no pool given: the only silent fallback
    assert env.scene_pool is None
    env.close()


def test_a_corrupt_checkpoint_is_called_not_a_checkpoint(tmp_path):
    from policies.grasping.ebm.policy import load_model

    f = tmp_path / "random.pt"
    f.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(ValueError, match="random.pt: not a checkpoint file") as e:
        load_model(f)
    assert "weights_only" not in str(e.value)  # never the advice to unpickle an untrusted file


@pytest.mark.parametrize("args,message", [
    (["--limit", "-1"], "--limit must be an integer >= 0, got -1"),
    (["--limit", "two"], "--limit must be an integer >= 0, got 'two'"),
    (["--workers", "-2"], "--workers must be an integer >= 0, got -2"),
    (["--threads", "0"], "--threads must be an integer >= 1, got 0"),
])
def test_bench_run_refuses_bad_counts(args, message):
    cmd = [sys.executable, "-m", "benchmarks.cli", "bench", "run", "--protocol", "quick", "--methods",
           "random+antipodal", "--out", "/nonexistent/never", *args]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and message in p.stderr, p.stderr


def test_view_selection_env_is_its_own_unwrapped_env_and_refuses_bad_actions():
    import gymnasium as gym

    import policies.rl  # noqa: F401
    from policies.rl.view_selection import ViewSelectionEnv

    env = gym.make("ActiveGrasp-ViewSelection-Procedural-v0", num_candidates=K)
    try:
        assert isinstance(env.unwrapped, ViewSelectionEnv) and env.unwrapped.action_space == gym.spaces.Discrete(K + 1)
        with pytest.raises(RuntimeError, match="call reset"):
            env.unwrapped.step(0)  # (gym.make's order check says so first, as gym.error.ResetNeeded)
        obs, _ = env.reset(seed=0)
        for bad, msg in [(1.5, "must be an integer"), ("1", "must be an integer"), (True, "must be an integer"),
                         (-1, "out of range"), (K + 1, "out of range")]:
            with pytest.raises(ValueError, match=msg):
                env.step(bad)
        with pytest.raises(ValueError, match="reset options must be a dict or None"):
            env.reset(seed=0, options="abc")
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(0)
    finally:
        env.close()


@pytest.mark.parametrize("kwargs,message", [
    ({"image_size": 0}, r"image_size must be an integer in \[1, 1024\]"),
    ({"image_size": 64.0}, r"image_size must be an integer in \[1, 1024\]"),
    ({"channels": "rgb"}, r"channels must be a sequence of names .* got the string 'rgb'"),
    ({"channels": ("rgb", "rgb")}, r"channels must be distinct names"),
    ({"depth_range": ("a", "b")}, r"depth_range must be a \(lo, hi\) pair of numbers"),
    ({"depth_range": (1.0, 0.5)}, r"depth_range must satisfy 0 <= lo < hi"),
    ({"scenes": []}, r"scenes must not be empty"),
    ({"grasp_policy": 3}, r"grasp_policy must be callable"),
])
def test_view_selection_env_arguments_are_checked(kwargs, message):
    from policies.rl.view_selection import ViewSelectionEnv

    env = ActiveGraspEnv(num_candidates=K)
    try:
        with pytest.raises((ValueError, TypeError), match=message):
            ViewSelectionEnv(env, **kwargs)
    finally:
        env.close()


@pytest.mark.slow
def test_checkers_accept_the_view_selection_env_built_every_way():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    import policies.rl  # noqa: F401
    from policies.rl.view_selection import ViewSelectionEnv

    made = gym.make("ActiveGrasp-ViewSelection-Procedural-v0", num_candidates=K)
    direct = ViewSelectionEnv(gym.make("ActiveGrasp-Procedural-v0", num_candidates=K))
    try:
        sb3_check(made.unwrapped, warn=False)
        gym_check(direct, skip_render_check=True)
    finally:
        made.close()
        direct.close()


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0


def _random_action(rng, k):
    r = rng.random()
    if r < 0.15:
        return int(rng.integers(0, k))  # a view, maybe masked
    if r < 0.2:
        rows = rng.uniform(GRASP_LOW, GRASP_HIGH, size=(int(rng.integers(1, 4)), 8))
        return (1, rows)
    pool = [(rng.normal(), 3), (0, float(rng.normal())), (0, int(rng.integers(-5, 2 * k))), (1, rng.normal(size=(2, 7))),
            (1, np.full((3, 8), np.inf)), (1, rng.normal(size=(40, 8))), ("1", [[0.0] * 8]), [int(rng.integers(9))],
            (0, np.nan), (np.nan, 0), (1, np.r_[ROW[:4], np.nan, ROW[5:]]), None, "grasp", 1e9, (0,), (0, 1, 2),
            (1, [[0.5] * 8, [0.5] * 5]), (1, {"rows": 1}), (True, 0), (0, [1, 2]), (1, np.array([["a"] * 8]))]
    return pool[int(rng.integers(len(pool)))]


def _random_options(rng, n_objects):
    pool = [None, {}, {"target": int(rng.integers(-3, n_objects + 3))}, {"target": float(rng.normal())},
            {"target": None}, {"target": "nothing"}, {"scene": int(rng.integers(100))}, {"scene": [1]},
            {"scene": {"format": 1}}, {"bogus": 1}, "options", {"target": np.int64(rng.integers(0, n_objects))},
            {"scene": "/nope.json"}, {"target": np.inf}]
    return pool[int(rng.integers(len(pool)))]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["ActiveGrasp-Procedural-v0", "ActiveGrasp-YCB-v0"])
def test_fuzz_random_actions_and_resets(env_id, request):
    import gymnasium as gym

    kwargs = {"num_candidates": K}
    if "YCB" in env_id:
        kwargs["object_set_kwargs"] = {"root": request.getfixturevalue("ycb_dir")}
    env = gym.make(env_id, disable_env_checker=True, **kwargs)
    base = env.unwrapped
    rng = np.random.default_rng(1234)
    fds = None
    seed = 5
    live = False
    try:
        seen = dict.fromkeys(("reset", "refused reset", "step", "refused step", "episode end"), 0)
        for i in range(120):
            if not live or rng.random() < 0.1:
                opts = _random_options(rng, base.config.num_objects)
                try:
                    env.reset(seed=seed, options=opts)
                    live = True
                    seen["reset"] += 1
                except ValueError:
                    live = False
                    seen["refused reset"] += 1
                    with pytest.raises((RuntimeError, gym.error.ResetNeeded), match="reset"):
                        env.step(0)
                if fds is None:
                    fds = _open_fds()
                continue
            before = _state(base)
            try:
                _, _, terminated, truncated, _ = env.step(_random_action(rng, K))
                live = not (terminated or truncated)
                seen["step"] += 1
                seen["episode end"] += not live
            except ValueError:
                seen["refused step"] += 1
                assert _same(before, _state(base)), f"step {i}: a refused action changed the episode"
        # the 120 draws reach every branch several times (measured: 10 resets, 43 refused, 12 steps, 55 refused, 4 ends)
        assert min(seen.values()) >= 2, seen
        obs, _ = env.reset(seed=seed)
        assert _open_fds() <= fds, "file handles leaked"
        fresh = gym.make(env_id, disable_env_checker=True, **kwargs)
        try:
            ref, _ = fresh.reset(seed=seed)
        finally:
            fresh.close()
        assert _same(obs, ref), "after the fuzzing, a valid reset must give a fresh env's observation"
    finally:
        env.close()
