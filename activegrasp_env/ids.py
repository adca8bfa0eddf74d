"""The Gymnasium ids of the project's envs, in one place (simulator-free: policies and tools may import it).

``ActiveGrasp-<Set>-v0`` are registered by ``import activegrasp_env``; the view-selection wrappers
``ActiveGrasp-ViewSelection-<Set>-v0`` by ``import policies.rl``.
"""
from __future__ import annotations

from .naming import did_you_mean

__all__ = ["ENV_IDS", "VIEW_SELECTION_ENV_IDS", "env_id_for", "object_set_of"]

ENV_IDS: dict[str, str] = {"ycb": "ActiveGrasp-YCB-v0", "procedural": "ActiveGrasp-Procedural-v0"}
"""object set -> id of the active-grasping env on it."""
VIEW_SELECTION_ENV_IDS: dict[str, str] = {"ycb": "ActiveGrasp-ViewSelection-YCB-v0",
                                          "procedural": "ActiveGrasp-ViewSelection-Procedural-v0"}
"""object set -> id of the RL view-selection wrapper on it (:mod:`policies.rl`)."""


def env_id_for(object_set: str) -> str:
    """The env id of an object set; ValueError naming the allowed sets."""
    if object_set not in ENV_IDS:
        raise ValueError(f"object_set must be one of {sorted(ENV_IDS)}, got {object_set!r}"
                         + did_you_mean(str(object_set), ENV_IDS))
    return ENV_IDS[object_set]


def object_set_of(env_id: str) -> str:
    """The object set of an env id (base or view-selection); ValueError naming the known ids."""
    known = {**{v: k for k, v in ENV_IDS.items()}, **{v: k for k, v in VIEW_SELECTION_ENV_IDS.items()}}
    name = env_id.split(":", 1)[-1]
    if name not in known:
        raise ValueError(f"unknown env id {env_id!r}{did_you_mean(name, known)} known: {sorted(known)}")
    return known[name]
