"""The interface every view selector implements (observation-only: no simulator imports).

A selector is reset at the start of an episode, then asked for the next view: ``select(observation)``
returns the index of an available candidate (``observation["candidate_mask"]`` is 1 there), never a
masked one. After a call, ``last_scores`` holds the per-candidate scores it ranked by (NaN where masked)
and ``last_timings`` the seconds its phases took, for plots.
"""
from __future__ import annotations

import abc

import numpy as np


class NoCandidateError(RuntimeError):
    """Raised by :meth:`ViewSelector.select` when the observation offers no available candidate."""


class ViewSelector(abc.ABC):
    """Chooses the next view among the candidates an observation offers."""

    name: str = ""

    def __init__(self) -> None:
        self.last_scores: np.ndarray | None = None
        """(K,) scores of the last :meth:`select` call (higher is better; NaN where masked)."""
        self.last_timings: dict[str, float] = {}
        """Seconds per phase of the last :meth:`select` call."""

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (selectors with state or randomness override this; call super)."""
        self.last_scores, self.last_timings = None, {}

    def use_grasp_policy(self, policy) -> bool:
        """Offered the grasp policy the selector's views will feed (the benchmark calls this once per worker,
        :func:`benchmarks.methods.build`). A selector whose score depends on a grasp model (ActiveGrasp's gain)
        takes the policy's model here; the others ignore it. Returns whether the selector now uses it."""
        return False

    model_sha256: str | None = None
    """SHA-256 of the grasp-model file the selector scores with (None: it uses none, or a model passed in); a
    benchmark record keeps it as ``selector_model_sha256``."""

    def select(self, observation: dict) -> int:
        """Index of the next view: the best-scoring available candidate."""
        mask = available(observation)
        scores = np.asarray(self.score(observation), dtype=np.float64)
        if scores.shape != mask.shape:
            raise ValueError(f"{type(self).__name__}.score returned shape {scores.shape}, expected {mask.shape}")
        scores = np.where(mask, scores, np.nan)
        self.last_scores = scores
        return int(np.nanargmax(scores))

    @abc.abstractmethod
    def score(self, observation: dict) -> np.ndarray:
        """(K,) scores of every candidate (masked ones are ignored); higher is better."""


def available(observation: dict) -> np.ndarray:
    """(K,) bool mask of the candidates a selector may choose; NoCandidateError when there is none."""
    mask = np.asarray(observation["candidate_mask"]).astype(bool)
    if not mask.any():
        raise NoCandidateError("no candidate view is available (all unreachable or visited)")
    return mask
