"""The view-from-above baseline: the highest available candidate, whatever the scene shows.

On ``occluded`` the view-outcome table's best fixed position is the view from above (40 % against 24 % for the
lowest; ``experiments/view_position``), and the two selectors that lead online (``rl:rl_main``, ``fisherrf``)
mostly look from above. This selector is that preference alone, blind to the observation's images, so a
selector that reads the scene has to beat it, not only random views.
"""
from __future__ import annotations

import numpy as np

from .base import ViewSelector, available


class TopViewSelector(ViewSelector):
    """Picks the available candidate whose camera is highest above the table (largest world z); ties (equal
    heights to the micrometre) go to the lowest index. Deterministic: no seed, no state."""

    name = "top"

    def score(self, observation: dict) -> np.ndarray:
        """The candidates' camera heights in metres (NaN where masked), rounded to 1 um so that floating-point
        noise in the planned poses cannot reorder candidates that sit at the same height."""
        mask = available(observation)
        heights = np.round(np.asarray(observation["candidate_poses"], dtype=np.float64)[:, 2, 3], 6)
        return np.where(mask, heights, np.nan)
