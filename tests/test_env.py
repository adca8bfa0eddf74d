"""The registered Gymnasium envs on the real simulator: protocol, spaces, determinism, bad input."""
from __future__ import annotations

import copy
import gc
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import activegrasp_env  # noqa: F401  (registers the ids)
from activegrasp_env.env import MAX_EPISODE_STEPS, ActiveGraspEnv
from activegrasp_env.observation import views_from_observation
from activegrasp_env.scene import Scene

from conftest import top_down_grasp


def _equal(a, b) -> bool:
    """Deep equality of observations/infos holding numpy arrays."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    return a == b


@pytest.fixture(scope="module")
def penv():
    env = gym.make("ActiveGrasp-Procedural-v0")
    yield env
    env.close()


def _grasp_rows(env) -> np.ndarray:
    """A scripted top-down grasp (from the views' target points) as a NaN-padded (16, 8) array."""
    g = top_down_grasp(env.unwrapped.world)
    rows = np.full((env.unwrapped.max_grasps, 8), np.nan)
    rows[0] = [*g.position, *g.quaternion, g.width]
    return rows


def test_import_registers_and_make_works_without_prior_import():
    code = "import gymnasium as gym; e = gym.make('activegrasp_env:ActiveGrasp-Procedural-v0'); print(e.spec.id); e.close()"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ActiveGrasp-Procedural-v0" in out.stdout
    assert "ActiveGrasp-YCB-v0" in gym.registry


def test_reset_follows_the_protocol(penv):
    obs, info = penv.reset(seed=0)
    env = penv.unwrapped
    assert penv.observation_space.contains(obs)
    assert obs["views_taken"] == 2 and obs["views_left"] == 2
    assert obs["view_valid"].tolist() == [1, 1, 0, 0]
    assert obs["candidate_poses"].shape == (128, 4, 4)
    assert 0 < obs["candidate_mask"].sum() <= 128
    # Candidates: on a sphere of radius 0.3-0.5 m around the *estimated* centroid, looking at it.
    c = info["centroid_estimate"]
    assert info["centroid_source"] == "target_mask"
    assert obs["candidate_centre"].dtype == np.float64 and np.array_equal(obs["candidate_centre"], c)  # in the observation
    assert np.array_equal(penv.observation_space["candidate_centre"].low, env.workspace[0])  # the clip bounds
    assert np.array_equal(penv.observation_space["candidate_centre"].high, env.workspace[1])
    d = obs["candidate_poses"][:, :3, 3] - c
    r = np.linalg.norm(d, axis=1)
    assert r.min() >= 0.3 - 1e-9 and r.max() <= 0.5 + 1e-9
    assert np.allclose(np.einsum("ki,ki->k", obs["candidate_poses"][:, :3, 2], -d / r[:, None]), 1.0)
    # The estimate comes from depth + mask, and lies near the true target.
    assert np.linalg.norm(c - env.world.target_position()) < 0.04
    # Observed views are what the camera saw from where it actually was.
    views = views_from_observation(obs)
    assert len(views) == 2 and all(v.target_mask.any() for v in views)
    assert np.allclose(views[1].pose, env.world.camera_pose())


def test_view_step_adds_a_view_and_grasp_terminates(penv):
    obs, _ = penv.reset(seed=1)
    idx = int(np.flatnonzero(obs["candidate_mask"])[0])
    obs2, reward, term, trunc, info = penv.step((0, idx))
    assert info.get("view_taken") and not term and not trunc and reward == 0.0
    assert obs2["views_taken"] == 3 and obs2["views_left"] == 1 and obs2["candidate_mask"][idx] == 0
    assert np.allclose(obs2["camera_poses"][2], obs["candidate_poses"][idx], atol=2e-3)
    obs3, reward, term, trunc, info = penv.step((1, _grasp_rows(penv)))
    assert term and not trunc
    assert info["outcome"] in {"success", "drop", "fail", "invalid"}
    assert reward == (1.0 if info["outcome"] == "success" else 0.0)
    for key in ("executed_index", "invalid_reason", "outcome_reason", "camera_path_length", "sim_time", "rejections"):
        assert key in info
    # The executor's reason comes with every outcome, not only Invalid.
    assert isinstance(info["outcome_reason"], str) and info["outcome_reason"]
    with pytest.raises(RuntimeError, match="terminated"):
        penv.step((0, 0))


def test_bad_actions_give_clear_errors(penv):
    obs, _ = penv.reset(seed=2)
    with pytest.raises(ValueError, match=r"\[0, 127\]"):
        penv.step((0, 128))
    with pytest.raises(ValueError, match=r"\[0, 127\]"):
        penv.step((0, -1))
    with pytest.raises(ValueError, match="integer"):
        penv.step((0, 1.5))
    with pytest.raises(ValueError, match="integer"):
        penv.step((0, "3"))
    with pytest.raises(ValueError, match="kind"):
        penv.step((2, 0))
    with pytest.raises(ValueError, match=r"\(N, 8\)"):
        penv.step((1, np.zeros((3, 7))))
    # A visited or unreachable view: no motion, flagged in info, budget consumed, never a crash.
    unreachable = np.flatnonzero(obs["candidate_mask"] == 0)
    if len(unreachable):
        pose = penv.unwrapped.world.camera_pose()
        o, r, term, _, info = penv.step((0, int(unreachable[0])))
        assert "view_rejected" in info and not term
        assert np.array_equal(penv.unwrapped.world.camera_pose(), pose)
        assert o["views_taken"] == 2 and o["views_left"] == 1
    with pytest.raises(ValueError, match="max_grasps=16"):
        penv.step((1, np.full((17, 8), np.nan)))
    idx = int(np.flatnonzero(penv.unwrapped._obs["candidate_mask"])[0])
    penv.step((0, idx))
    # A view once the budget is spent is a legal action: the episode ends as Invalid, reward 0.
    o, r, term, trunc, info = penv.step((0, idx))
    assert term and not trunc and r == 0.0
    assert info["outcome"] == "invalid" and info["outcome_reason"] == "view requested after the view budget was spent"
    assert info["invalid_reason"] == info["outcome_reason"] and info["executed_index"] == -1
    assert penv.observation_space.contains(o)
    with pytest.raises(RuntimeError, match="terminated"):
        penv.step((0, idx))
    # Revisiting is flagged, deterministic and harmless (checked before the budget ran out above).


def test_revisit_is_flagged(penv):
    obs, _ = penv.reset(seed=3)
    idx = int(np.flatnonzero(obs["candidate_mask"])[0])
    penv.step((0, idx))
    o, _, _, _, info = penv.step((0, idx))
    assert info["view_rejected"] == "already visited"
    assert o["views_taken"] == 3


def test_bad_grasp_rows_are_rejected_and_all_rejected_is_invalid(penv):
    penv.reset(seed=4)
    rows = np.full((16, 8), np.nan)
    rows[0] = [0.5, 0.0, 0.1, np.nan, 0, 0, 1, 0.08]
    with pytest.raises(ValueError, match="grasp row 0 mixes NaN"):  # not an action: refused before anything moves
        penv.step((1, rows))
    rows[0] = [0.5, 0.0, 0.1, 0, 0, 0, 0, 0.08]
    rows[1] = [0.5, 0.9, 0.1, 1, 0, 0, 0, 0.08]  # within the action bounds, beyond the table's y range of 0.6 m
    _, reward, term, _, info = penv.step((1, rows))
    assert term and reward == 0.0 and info["outcome"] == "invalid"
    assert info["executed_index"] == -1 and "rejected" in info["invalid_reason"]
    assert info["outcome_reason"] == info["invalid_reason"]
    assert "zero-norm" in info["rejections"][0] and "off the table" in info["rejections"][1]
    penv.reset(seed=4)
    _, _, _, _, info = penv.step((1, np.full((16, 8), np.nan)))
    assert info["outcome"] == "invalid" and info["invalid_reason"] == "no grasp given"


def test_step_before_reset_errors():
    env = gym.make("ActiveGrasp-Procedural-v0")
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step((0, 0))
    env.close()
    env.close()


def _rollout(seed: int, **kwargs):
    env = gym.make("ActiveGrasp-Procedural-v0", **kwargs)
    try:
        o0, i0 = env.reset(seed=seed)
        idx = int(np.flatnonzero(o0["candidate_mask"])[-1])
        step1 = env.step((0, idx))
        step2 = env.step((1, _grasp_rows(env)))
        return (o0, i0), step1, step2
    finally:
        env.close()


def test_same_seed_same_actions_identical_everything():
    a, b = _rollout(5), _rollout(5)
    assert _equal(a, b)
    c = _rollout(6)
    assert not _equal(a[0][0]["rgb"], c[0][0]["rgb"])


def test_scene_file_and_target_options(penv, tmp_path):
    obs, info = penv.reset(seed=7)
    path = tmp_path / "s.json"
    Scene.from_dict(info["scene"]).save(path)
    o1, i1 = penv.reset(seed=0, options={"scene": str(path), "target": 3})
    assert i1["target_index"] == 3
    o2, i2 = penv.reset(seed=0, options={"scene": Scene.load(path), "target": 3})
    assert _equal(o1, o2)
    with pytest.raises(ValueError, match="out of range"):
        penv.reset(options={"scene": str(path), "target": 99})
    with pytest.raises(ValueError, match="unknown reset option"):
        penv.reset(options={"sceen": str(path)})


def test_pickle_copy_and_close_twice():
    env = gym.make("ActiveGrasp-Procedural-v0", num_candidates=32)
    try:
        o, _ = env.reset(seed=8)
        clone = pickle.loads(pickle.dumps(env.unwrapped))
        dup = copy.deepcopy(env.unwrapped)
        for e in (clone, dup):
            assert e.observation_space == env.observation_space and e.action_space == env.action_space
            o2, _ = e.reset(seed=8)
            assert _equal(o, o2)
            e.close()
            e.close()
    finally:
        env.close()
        env.close()


def test_render_rgb_array():
    env = gym.make("ActiveGrasp-Procedural-v0", render_mode="rgb_array", num_candidates=16)
    try:
        env.reset(seed=0)
        img = env.render()
        assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
        assert img.std() > 5
    finally:
        env.close()
    from activegrasp_env.env import ActiveGraspEnv

    with pytest.raises(ValueError, match="render_mode"):
        ActiveGraspEnv(render_mode="human")


def _check_env_without_warnings(env) -> None:
    """Gymnasium's env checker, with every warning recorded and none allowed. Garbage of earlier tests in this
    process is collected first: its ResourceWarnings (an unclosed file) would otherwise land here."""
    gc.collect()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_check_env_procedural_without_warnings():
    env = gym.make("ActiveGrasp-Procedural-v0", num_candidates=16)
    try:
        _check_env_without_warnings(env)
    finally:
        env.close()


@pytest.mark.slow
def test_check_env_ycb_without_warnings(ycb_dir):
    env = gym.make("ActiveGrasp-YCB-v0", num_candidates=16, object_set_kwargs={"root": ycb_dir})
    try:
        _check_env_without_warnings(env)
        obs, info = env.reset(seed=0)
        assert info["scene"]["object_set"] == "ycb" and info["scene_source"] == "pool"
    finally:
        env.close()


def test_spaces_are_bounded_and_hold_the_observations(penv):
    """Pose and intrinsics boxes have finite bounds that fit what they hold."""
    space = penv.observation_space
    for key, sub in space.spaces.items():
        if isinstance(sub, gym.spaces.Box):
            assert np.all(np.isfinite(sub.low)) and np.all(np.isfinite(sub.high)), key
    for key in ("camera_poses", "candidate_poses"):
        assert np.all(space[key].low[:, :3, :3] == -1.0) and np.all(space[key].high[:, :3, :3] == 1.0)
    cand = space["candidate_poses"]
    # Candidates: table x/y and grasp z range, widened by the largest candidate radius (0.5 m).
    assert np.allclose(cand.low[0, :3, 3], [-0.75, -1.1, -0.52]) and np.allclose(cand.high[0, :3, 3], [1.5, 1.1, 1.1])
    K = space["intrinsics"]
    assert K.high[0, 2] == 256 and K.high[1, 2] == 256 and K.low[2, 2] == 0.0 and K.high[2, 2] == 1.0
    obs, _ = penv.reset(seed=11)
    assert space.contains(obs)
    # An empty view slot (all zeros) is inside the space too.
    assert obs["view_valid"][3] == 0 and not obs["camera_poses"][3].any()


def test_registered_ids_have_a_time_limit_that_fits_the_protocol():
    for env_id in ("ActiveGrasp-Procedural-v0", "ActiveGrasp-YCB-v0"):
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == MAX_EPISODE_STEPS
    assert MAX_EPISODE_STEPS >= 128 + 1  # view budgets up to the default candidate count, plus the grasp
    env = gym.make("ActiveGrasp-Procedural-v0")
    assert isinstance(env, gym.wrappers.TimeLimit)
    env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"num_objects": 0}, r"num_objects must be an integer in \[1, 30\], got 0"),
        ({"num_objects": 1000}, r"num_objects must be an integer in \[1, 30\], got 1000"),
        ({"num_objects": 2.5}, r"num_objects must be an integer in \[1, 30\]"),
        ({"num_objects": True}, r"num_objects must be an integer in \[1, 30\], got True \(bool\)"),
        ({"num_candidates": 0}, r"num_candidates must be an integer in \[1, 1024\], got 0"),
        ({"num_candidates": 5000}, r"num_candidates must be an integer in \[1, 1024\], got 5000"),
        ({"view_budget": -1}, r"view_budget must be an integer in \[0, 128\], got -1"),
        ({"view_budget": 9, "num_candidates": 8}, r"view_budget must be an integer in \[0, 8\], got 9"),
        ({"max_grasps": 0}, r"max_grasps must be an integer in \[1, 256\], got 0"),
        ({"num_initial_views": 3}, r"num_initial_views must be an integer in \[1, 2\], got 3"),
        ({"image_size": 64}, r"image_size must be an int in \[256, 1024\] .*got 64"),
        ({"image_size": 100000}, r"image_size must be an int in \[256, 1024\] .*got 100000"),
        ({"image_size": "256"}, r"image_size must be an int in \[256, 1024\] .*got '256'"),
        ({"image_size": (320, 64)}, r"image_size must be .*\(width, height\).*got \(320, 64\)"),
        ({"renderer": "opengl"}, r"renderer must be one of \('tiny', 'egl'\)"),
        ({"object_set": "kitchen"}, r"object_set must be one of \('procedural', 'ycb', 'primitives', 'training', 'shapes'\)"),
        ({"gripper": "free_hand"}, r"gripper must be 'arm'"),
        ({"view_cost": float("nan")}, r"view_cost must be a number in \[0, 1\]"),
        ({"view_cost": -1}, r"view_cost must be a number in \[0, 1\].*negative cost pays for looking.*got -1"),
        ({"view_cost": 1.5}, r"view_cost must be a number in \[0, 1\].*got 1.5"),
        ({"view_cost": "0.1"}, r"view_cost must be a number in \[0, 1\].*got '0.1'"),
        ({"scene_source": "disk"}, r"scene_source must be one of \('auto', 'pool', 'generate'\)"),
        ({"scene_source": "pool", "num_objects": 4}, r"scene_source='pool'.*num_objects=10.*4"),
        ({"scene_pool": "/nonexistent/pool"}, r"scene_source='auto': the scene pool '/nonexistent/pool' cannot be used: no scene pool"),
        ({"scene_pool": "/nonexistent/pool", "scene_source": "generate"}, r"scene_pool='/nonexistent/pool' is given but scene_source='generate' never uses it"),
        ({"scene_source": "generate", "scene_pool": "."}, r"scene_source='generate' never uses it"),
    ],
)
def test_argument_errors_name_the_argument_and_the_allowed_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ActiveGraspEnv(**kwargs)


def test_seeded_resets_draw_from_the_scene_pool_deterministically():
    env = ActiveGraspEnv(num_candidates=8)
    try:
        assert env.scene_source == "auto" and env.scene_pool is not None and len(env.scene_pool) >= 100
        _, a = env.reset(seed=21)
        _, b = env.reset(seed=21)
        _, c = env.reset(seed=22)
        assert a["scene_source"] == b["scene_source"] == "pool"
        assert a["scene_pool_index"] == b["scene_pool_index"] and _equal(a["scene"], b["scene"])
        assert a["scene"] == Scene.load(env.scene_pool.root / env.scene_pool.files[a["scene_pool_index"]]).to_dict()
        assert c["scene_pool_index"] != a["scene_pool_index"]
        # Pool scenes come from seeds disjoint from the fixed benchmark scenes (seeds 0-9).
        assert min(s for s in env.scene_pool.seeds) >= 1000
    finally:
        env.close()


def test_a_pool_of_scene_target_pairs_gives_the_env_its_targets(tmp_path):
    """``scene_pool`` may name an index file whose entries set the target (a pool of (scene, target) pairs, as
    ``benchmarks.protocol_pool`` writes): a reset from it grasps for that entry's target."""
    import json
    import shutil

    src_dir = ActiveGraspEnv(num_candidates=8).scene_pool.root  # the shipped pool (nothing built yet)
    index = json.loads((src_dir / "index.json").read_text())
    e = index["scenes"][0]
    shutil.copy(src_dir / e["file"], tmp_path / e["file"])
    scene = Scene.load(tmp_path / e["file"])
    other = scene.objects[(scene.target + 1) % len(scene.objects)].name
    index["scenes"] = [dict(e, target=other)]
    (tmp_path / "pairs.json").write_text(json.dumps(index))
    env = ActiveGraspEnv(num_candidates=8, scene_source="pool", scene_pool=str(tmp_path / "pairs.json"))
    try:
        _, info = env.reset(seed=0)
        assert info["scene_source"] == "pool" and info["target_name"] == other
        assert info["target_index"] == (scene.target + 1) % len(scene.objects)
    finally:
        env.close()


def test_the_initial_view_can_be_moved():
    """``initial_eyes`` moves the fixed initial views (a protocol's ``[env] initial_eyes``): the first view is taken
    from the given eye, looking at the clutter region; a wrong count, shape or place is refused by name."""
    from activegrasp_env.env_config import EnvConfig

    low = (0.2, -0.35, 0.2)  # low, from the robot's right
    assert EnvConfig(num_initial_views=1, initial_eyes=[list(low)]).protocol().initial_eyes == (low,)
    assert EnvConfig(num_initial_views=1).protocol().initial_eyes == ((0.25, -0.25, 0.45),)  # the paper's first
    for bad, match in (([low, low], r"must be 1 camera position"), ([(0.2, 0.1)], "must be 1 camera position"),
                       ([(0.2, 0.1, float("nan"))], "must be 1"), ([(3.0, 0.0, 0.3)], "outside the box"),
                       ("up", "must be 1")):
        with pytest.raises(ValueError, match=match):
            EnvConfig(num_initial_views=1, initial_eyes=bad)
    env = ActiveGraspEnv(num_candidates=8, num_initial_views=1, initial_eyes=[low])
    try:
        obs, info = env.reset(seed=0)
        assert info["initial_views_reached"] == [True]  # the arm reaches it (measured; (0.15, 0, 0.2) it does not)
        assert np.allclose(obs["camera_poses"][0][:3, 3], low, atol=0.01)
        default = ActiveGraspEnv(num_candidates=8, num_initial_views=1)
        try:
            ref, _ = default.reset(seed=0)
        finally:
            default.close()
        assert not np.allclose(obs["camera_poses"][0], ref["camera_poses"][0])
    finally:
        env.close()


def test_generate_is_still_available_and_auto_falls_back_to_it():
    env = ActiveGraspEnv(num_candidates=8, num_objects=3)  # the pool holds 10-object scenes
    try:
        assert env.scene_pool is None
        _, info = env.reset(seed=0)
        assert info["scene_source"] == "generate" and info["scene_pool_index"] == -1 and len(info["scene"]["objects"]) == 3
    finally:
        env.close()
    env = ActiveGraspEnv(num_candidates=8, scene_source="generate")
    try:
        _, info = env.reset(seed=0)
        assert info["scene_source"] == "generate" and len(info["scene"]["objects"]) == 10
    finally:
        env.close()


def test_random_agent_never_crashes():
    """10 seeded episodes of action_space.sample() through gym.make's wrappers: no exception, no warning."""
    env = gym.make("ActiveGrasp-Procedural-v0", num_candidates=16, view_budget=1)
    env.action_space.seed(0)
    ends = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            for ep in range(10):
                obs, info = env.reset(seed=1000 + ep)
                for t in range(env.unwrapped.view_budget + 1):
                    obs, reward, term, trunc, info = env.step(env.action_space.sample())
                    assert env.observation_space.contains(obs) and not trunc
                    if term:
                        break
                assert term, "every episode ends within view_budget + 1 steps"
                assert reward == (1.0 if info["outcome"] == "success" else 0.0) and info["outcome_reason"]
                ends.append(info["outcome_reason"])
    finally:
        env.close()
    assert len(ends) == 10
    assert "view requested after the view budget was spent" in ends  # the action that used to raise


def test_ycb_assets_missing_says_how_to_get_them(tmp_path):
    env = gym.make("ActiveGrasp-YCB-v0", object_set_kwargs={"root": str(tmp_path / "nowhere")})
    with pytest.raises(FileNotFoundError, match="download ycb"):
        env.reset(seed=0)
    env.close()


def test_async_vector_env_runs_an_episode():
    # "spawn" (or "forkserver"): a forked child of a process that already ran PyTorch's OpenMP pool hangs.
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("activegrasp_env:ActiveGrasp-Procedural-v0", num_candidates=16)] * 2, context="spawn"
    )
    try:
        obs, infos = envs.reset(seed=[0, 1])
        assert obs["rgb"].shape[0] == 2
        idx = [int(np.flatnonzero(obs["candidate_mask"][i])[0]) for i in range(2)]
        # A batch of OneOf actions is a tuple with one (kind, value) pair per env.
        obs, r, term, trunc, infos = envs.step(((0, np.int64(idx[0])), (0, np.int64(idx[1]))))
        assert obs["views_taken"].tolist() == [3, 3]
        grasps = np.full((2, 16, 8), np.nan)
        obs, r, term, trunc, infos = envs.step(((1, grasps[0]), (1, grasps[1])))
        assert term.tolist() == [True, True]
        assert list(infos["outcome"]) == ["invalid", "invalid"]
    finally:
        envs.close()


def test_snapshot_restore_continues_bitwise():
    """With ``restore_after_reset``, reset-then-view and restore-then-view give the same view bits and the same
    outcome (the view-outcome table's premise); a snapshot dies with its episode. Without the option the first
    continuation differs in PyBullet's warm-started contacts (docs/env.md, "Snapshots")."""
    env = ActiveGraspEnv(restore_after_reset=True)
    obs, _ = env.reset(seed=1)
    rows = _grasp_rows(env)
    reachable = np.flatnonzero(obs["candidate_mask"])
    for idx in (int(reachable[0]), int(reachable[-1])):  # (one restore in the reset was not enough for the last one)
        obs, _ = env.reset(seed=1)
        snap = env.snapshot()
        runs = []
        for restored in (False, True):
            if restored:
                assert _equal(env.restore(snap), obs)
            after_view, _, _, _, view_info = env.step((0, idx))
            _, reward, term, _, end = env.step((1, rows))
            runs.append((after_view, view_info, reward, end))
        assert term and _equal(runs[0], runs[1]), idx
        assert runs[0][0]["views_taken"] == obs["views_taken"] + 1
    with pytest.raises(TypeError, match="EnvSnapshot"):
        env.restore({"rgb": obs["rgb"]})
    env.reset(seed=3)
    with pytest.raises(ValueError, match="earlier episode"):
        env.restore(snap)
    env.close()
    with pytest.raises(ValueError, match="restore_after_reset must be True or False"):
        ActiveGraspEnv(restore_after_reset="yes")
