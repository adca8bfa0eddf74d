"""View selectors: the interface, and the random selector on synthetic masks and on the real env."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import activegrasp_env  # noqa: F401  (registers the env ids)

from policies.views import NoCandidateError, RandomViewSelector, ViewSelector, make_selector
from policies.views.top import TopViewSelector


def _obs(mask) -> dict:
    return {"candidate_mask": np.asarray(mask, dtype=np.int8)}


def test_random_never_picks_a_masked_candidate_and_is_seeded():
    mask = np.zeros(128, np.int8)
    mask[[3, 17, 64, 100]] = 1
    a, b = RandomViewSelector(seed=1), RandomViewSelector(seed=1)
    picks = [a.select(_obs(mask)) for _ in range(50)]
    assert set(picks) <= {3, 17, 64, 100} and len(set(picks)) == 4
    assert picks == [b.select(_obs(mask)) for _ in range(50)]
    assert np.isnan(a.last_scores[0]) and np.isfinite(a.last_scores[3])
    a.reset(seed=1)
    assert a.select(_obs(mask)) == picks[0]


def test_no_available_candidate_is_a_clear_error():
    with pytest.raises(NoCandidateError, match="no candidate view is available"):
        RandomViewSelector().select(_obs(np.zeros(8)))


def test_the_interface_is_abstract_and_checks_score_shapes():
    with pytest.raises(TypeError):
        ViewSelector()

    class Bad(ViewSelector):
        def score(self, observation):
            return np.zeros(3)

    with pytest.raises(ValueError, match="shape"):
        Bad().select(_obs(np.ones(8)))


def test_random_selector_drives_the_real_env():
    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=3, view_budget=2)
    try:
        obs, _ = env.reset(seed=0)
        sel = RandomViewSelector(seed=0)
        while obs["views_left"] > 0 and obs["candidate_mask"].any():
            i = sel.select(obs)
            assert obs["candidate_mask"][i] == 1
            obs, _, terminated, _, info = env.step((0, i))
            assert info.get("view_taken"), info
            assert not terminated
        assert obs["views_taken"] == 4
    finally:
        env.close()


def _poses_at(offsets) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(offsets), 1, 1))
    poses[:, :3, 3] = np.asarray(offsets, dtype=np.float64) + np.array([0.5, 0.0, 0.1])
    return poses


def test_top_picks_the_steepest_available_view_not_the_highest_camera():
    # elevations: 30 deg far away (the highest camera), 80 deg, 45 deg, 80 deg (a tie), 10 deg
    def at(el_deg, r):
        e = np.radians(el_deg)
        return [r * np.cos(e), 0.0, r * np.sin(e)]

    offsets = [at(30, 1.0), at(80, 0.3), at(45, 0.5), at(80, 0.45), at(10, 0.4)]
    sel = make_selector("top")
    assert isinstance(sel, TopViewSelector)
    obs = {"candidate_mask": np.ones(5, np.int8), "candidate_poses": _poses_at(offsets),
           "candidate_centre": np.array([0.5, 0.0, 0.1])}
    assert sel.select(obs) == 1  # not 0, the highest camera; the tie at 80 deg goes to the lowest index
    obs["candidate_mask"] = np.array([1, 0, 1, 0, 1], np.int8)
    assert sel.select(obs) == 2  # the steepest one left
    assert np.isnan(sel.last_scores[1]) and sel.last_scores[2] == pytest.approx(np.sin(np.radians(45)), abs=1e-6)


def test_top_selector_takes_the_steepest_reachable_views_in_the_real_env():
    env = gym.make("ActiveGrasp-Procedural-v0", num_objects=3, view_budget=2)
    try:
        obs, _ = env.reset(seed=0)
        sel = make_selector("top")
        sel.reset(seed=0)
        while obs["views_left"] > 0 and obs["candidate_mask"].any():
            mask = obs["candidate_mask"].astype(bool)
            d = obs["candidate_poses"][:, :3, 3] - obs["candidate_centre"]
            elevation = d[:, 2] / np.linalg.norm(d, axis=1)
            i = sel.select(obs)
            assert mask[i] and elevation[i] >= elevation[mask].max() - 1e-6
            obs, _, terminated, _, info = env.step((0, i))
            assert info.get("view_taken"), info
            assert not terminated
    finally:
        env.close()
