"""Reinforcement-learning interfaces (stable-baselines3 / sb3-contrib) on top of the ActiveGrasp envs.

Importing this package registers the view-selection env ids (it does not import stable-baselines3; the
wrapper only needs gymnasium)::

    import gymnasium as gym
    import policies.rl  # registers the ids below
    env = gym.make("ActiveGrasp-ViewSelection-Procedural-v0", early_grasp=False)
    # or, without the import: gym.make("policies.rl:ActiveGrasp-ViewSelection-YCB-v0")

=========================================  ==================================================================
id                                         what
=========================================  ==================================================================
``ActiveGrasp-ViewSelection-YCB-v0``       :class:`ViewSelectionEnv` on ``ActiveGrasp-YCB-v0``
``ActiveGrasp-ViewSelection-Procedural-v0``  :class:`ViewSelectionEnv` on ``ActiveGrasp-Procedural-v0``
=========================================  ==================================================================

Keyword arguments of ``gym.make`` go to the wrapper or the env, see :func:`make_view_selection_env`.
Training: ``activegrasp train rl`` (:mod:`policies.rl.training`).
"""
from gymnasium.envs.registration import register as _register
from gymnasium.envs.registration import registry as _registry

from activegrasp_env.ids import VIEW_SELECTION_ENV_IDS

from .view_selection import (ObservationEncoder, ViewSelectionEnv, area_downsample, generate_scenes,
                             make_view_selection_env, observation_space)

VIEW_SELECTION_IDS = VIEW_SELECTION_ENV_IDS
"""object set -> view-selection env id (:data:`activegrasp_env.ids.VIEW_SELECTION_ENV_IDS`)."""
for _set, _id in VIEW_SELECTION_IDS.items():
    if _id not in _registry:
        _register(id=_id, entry_point="policies.rl.view_selection:make_view_selection_env", kwargs={"object_set": _set})

__all__ = ["ObservationEncoder", "VIEW_SELECTION_IDS", "ViewSelectionEnv", "area_downsample", "generate_scenes",
           "make_view_selection_env", "observation_space"]
