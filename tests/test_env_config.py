"""EnvConfig: documented defaults, strict merging of keyword arguments, and the env built from it."""
from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import pytest

import activegrasp_env  # noqa: F401  (registers the env ids)
from activegrasp_env.env import ActiveGraspEnv
from activegrasp_env.env_config import EnvConfig


def test_every_field_is_documented():
    import inspect

    src = inspect.getsource(EnvConfig)
    for f in dataclasses.fields(EnvConfig):
        after = src.split(f"    {f.name}:", 1)[1].split("\n", 2)
        assert after[1].strip().startswith('"""'), f"field {f.name} has no docstring"


def test_unknown_keys_are_errors_naming_the_allowed_ones():
    with pytest.raises(ValueError, match=r"'view_budgt' \(did you mean 'view_budget'\?\).*allowed: \['object_set'"):
        EnvConfig.merge(view_budgt=3)
    with pytest.raises(ValueError, match="unknown env option"):
        ActiveGraspEnv(num_candidate=8)
    with pytest.raises(ValueError, match="did you mean 'view_budget'"):
        gym.make("ActiveGrasp-Procedural-v0", view_budgt=3)


def test_merge_over_a_config_and_over_registered_kwargs():
    base = EnvConfig(object_set="ycb", view_budget=4)
    cfg = EnvConfig.merge(base, view_budget=1, num_candidates=8)
    assert (cfg.object_set, cfg.view_budget, cfg.num_candidates) == ("ycb", 1, 8)
    assert EnvConfig.merge({"max_grasps": 3}).max_grasps == 3
    env = ActiveGraspEnv(base, num_candidates=8)
    assert env.config.object_set == "ycb" and env.view_budget == 4 and env.protocol.num_candidates == 8
    made = gym.make("ActiveGrasp-YCB-v0", view_budget=3, num_candidates=8)
    assert made.unwrapped.config.object_set == "ycb" and made.unwrapped.config.view_budget == 3
    made.close()


def test_values_are_checked_and_normalised():
    assert EnvConfig(image_size=320).width_height == (320, 320)
    assert EnvConfig(object_set_kwargs=None).object_set_kwargs == {}
    with pytest.raises(ValueError, match="renderer must be one of .*did you mean 'egl'"):
        EnvConfig(renderer="eg1")
    with pytest.raises(ValueError, match="image_size"):
        EnvConfig(image_size=64)
    with pytest.raises(TypeError, match="config must be"):
        EnvConfig.merge(42)


def test_env_with_a_config_pickles():
    env = ActiveGraspEnv(EnvConfig(num_candidates=8, view_budget=1))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config == env.config
