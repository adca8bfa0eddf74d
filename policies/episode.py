"""One episode of the active-grasping protocol, the loop every caller shares (the benchmark's trial worker, the
demo, the env speed script): reset, then views chosen by a selector while the budget lasts and a reachable
candidate is left, then one grasp decision and its execution.

    from policies.episode import play_episode
    ep = play_episode(env, selector, grasp_policy, seed=0)
    ep.end["outcome"], ep.chosen_views, ep.timings

The loop only talks to the env through ``reset`` / ``step`` and the observation, so it works on any env with the
ActiveGrasp observation and action (:mod:`activegrasp_env.actions`). :class:`Episode` is filled in as the episode
runs: a caller that catches an exception reads ``episode.stage`` to know where it happened.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from activegrasp_env.observation import views_from_observation

STAGES = ("reset", "select", "view_step", "grasp_decision", "grasp_execution", "done")
"""The stages of an episode, in order (:attr:`Episode.stage`)."""


def _timings() -> dict[str, Any]:
    return {"reset": None, "select": [], "view_step": [], "grasp_decision": None, "grasp_execution": None}


@dataclass
class Episode:
    """What one episode did. Times are wall-clock seconds (``timings``: one entry per view for ``select`` and
    ``view_step``)."""

    stage: str = "reset"
    """The stage running now or when the episode stopped (one of :data:`STAGES`; ``"done"`` at the end)."""
    reset_info: dict = field(default_factory=dict)
    """The ``info`` of ``env.reset``."""
    chosen_views: list[int] = field(default_factory=list)
    """The candidate index of every view the selector asked for, in order."""
    view_rejections: list[tuple[int, str]] = field(default_factory=list)
    """(candidate, why) of the views the env did not take."""
    view_scores: list[np.ndarray | None] = field(default_factory=list)
    """Per view asked for: the selector's ``last_scores`` after that choice (a copy; None for a selector that keeps
    none), the candidate scores it ranked by (NaN where masked)."""
    observation: dict | None = None
    """The observation the grasp policy saw (after the last view)."""
    grasps: np.ndarray | None = None
    """The grasp rows sent to the env."""
    p_success: np.ndarray | None = None
    """The grasp policy's success probability per row (NaN where it has none)."""
    reward: float = 0.0
    """The reward of the grasp step."""
    end: dict = field(default_factory=dict)
    """The ``info`` of the grasp step (``outcome``, ``outcome_reason``, ``executed_index``, ...)."""
    timings: dict[str, Any] = field(default_factory=_timings)

    @property
    def executed_p_success(self) -> float | None:
        """p_S of the executed row, or None (no row executed, or the policy has no probabilities)."""
        k = int(self.end.get("executed_index", -1))
        prob = np.asarray(self.p_success if self.p_success is not None else [], dtype=np.float64).reshape(-1)
        return float(prob[k]) if 0 <= k < len(prob) and np.isfinite(prob[k]) else None


def _scores_copy(scores) -> np.ndarray | None:
    """A float copy of a selector's ``last_scores``, or None (none kept, or not a 1-D array of numbers)."""
    if scores is None:
        return None
    try:
        a = np.array(scores, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        return None
    return a if a.ndim == 1 else None


def play_episode(env, selector, grasp_policy, *, seed: int | None = None, options: dict | None = None,
                 reset_selector: bool = True, episode: Episode | None = None,
                 on_reset: Callable[[dict, dict], None] | None = None,
                 on_view: Callable[[int, dict], None] | None = None) -> Episode:
    """Play one episode of ``env`` with ``selector`` (a :class:`~policies.views.base.ViewSelector`) and
    ``grasp_policy`` (a :class:`~policies.grasping.base.GraspPolicy`); returns the filled :class:`Episode`.

    ``seed`` seeds the env reset, the selector's reset (unless ``reset_selector`` is False: a caller that seeds its
    selector once for many episodes) and the grasp policy. ``options`` go to ``env.reset``. ``episode``: an
    Episode to fill (so the caller still holds it if an exception escapes). ``on_reset(observation, info)`` is
    called after the reset (a check that raises stops the episode in its ``"reset"`` stage); ``on_view(index,
    step_info)`` after each view step.
    """
    ep = episode if episode is not None else Episode()
    t_ = ep.timings
    ep.stage = "reset"
    t = time.perf_counter()
    if reset_selector:
        selector.reset(seed)
    obs, ep.reset_info = env.reset(seed=seed, options=options)
    t_["reset"] = time.perf_counter() - t
    if on_reset is not None:
        on_reset(obs, ep.reset_info)
    while int(obs["views_left"]) > 0 and np.asarray(obs["candidate_mask"]).any():
        ep.stage = "select"
        t = time.perf_counter()
        idx = int(selector.select(obs))
        t_["select"].append(time.perf_counter() - t)
        ep.view_scores.append(_scores_copy(getattr(selector, "last_scores", None)))
        ep.stage = "view_step"
        t = time.perf_counter()
        obs, _, terminated, _, step = env.step((0, idx))
        t_["view_step"].append(time.perf_counter() - t)
        ep.chosen_views.append(idx)
        if not step.get("view_taken"):
            ep.view_rejections.append((idx, str(step.get("view_rejected", ""))))
        if on_view is not None:
            on_view(idx, step)
        if terminated:  # not reached while views are left; kept for user envs
            break
    ep.observation = obs
    ep.stage = "grasp_decision"
    t = time.perf_counter()
    rows, prob = grasp_policy.predict(views_from_observation(obs), max_grasps=env.unwrapped.max_grasps, seed=seed)
    t_["grasp_decision"] = time.perf_counter() - t
    ep.grasps = np.asarray(rows, dtype=np.float64)
    ep.p_success = np.asarray(prob, dtype=np.float64).reshape(-1)
    ep.stage = "grasp_execution"
    t = time.perf_counter()
    _, reward, _, _, ep.end = env.step((1, ep.grasps))
    t_["grasp_execution"] = time.perf_counter() - t
    ep.reward = float(reward)
    ep.stage = "done"
    return ep
