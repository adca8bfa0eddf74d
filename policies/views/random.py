"""The random view selector: uniformly among the available candidates, from its own seeded stream."""
from __future__ import annotations

import numpy as np

from .base import ViewSelector, available


class RandomViewSelector(ViewSelector):
    """Picks an available candidate uniformly at random (the paper's random baseline)."""

    name = "random"

    def __init__(self, seed: int | None = None):
        super().__init__()
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; a seed restarts the stream (same seed, same observations -> same views)."""
        super().reset(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def score(self, observation: dict) -> np.ndarray:
        """Uniform random scores, drawn only for the available candidates (so the draw never picks a masked one)."""
        mask = available(observation)
        scores = np.full(mask.shape, np.nan)
        scores[mask] = self._rng.random(int(mask.sum()))
        return scores
