"""The view-from-above baseline: the available candidate looking most steeply down, whatever the scene shows.

On ``occluded`` the view-outcome table's best fixed position is the view from above (40 % against 24 % for the
lowest; ``experiments/view_position``), and the two selectors that lead online (``rl:rl_main``, ``fisherrf``)
mostly look from above. This selector is that preference alone, blind to the observation's images, so a
selector that reads the scene has to beat it, not only random views.
"""
from __future__ import annotations

import numpy as np

from .base import ViewSelector, available


class TopViewSelector(ViewSelector):
    """Picks the available candidate of highest elevation above the candidates' centre (the sine of the angle
    between the horizontal and the line from the centre to the camera; the env draws each candidate's distance
    at random, so this is not the same as the highest camera). Ties (equal to 1e-6) go to the lowest index.
    Deterministic: no seed, no state."""

    name = "top"

    def score(self, observation: dict) -> np.ndarray:
        """Each candidate's elevation sine in [-1, 1] (NaN where masked), rounded to 1e-6 so that floating-point
        noise in the planned poses cannot reorder candidates at the same elevation."""
        mask = available(observation)
        offsets = np.asarray(observation["candidate_poses"], dtype=np.float64)[:, :3, 3] - \
            np.asarray(observation["candidate_centre"], dtype=np.float64)
        elevation = offsets[:, 2] / np.maximum(np.linalg.norm(offsets, axis=1), 1e-12)
        return np.where(mask, np.round(elevation, 6), np.nan)
