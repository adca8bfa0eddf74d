"""The interface every grasp policy implements (observation-only: no simulator imports)."""
from __future__ import annotations

import abc
from typing import Sequence

import numpy as np

from activegrasp_env.types import GRASP_COLUMNS, RGBDView

GRASP_ROW = len(GRASP_COLUMNS)
"""Columns of a grasp row: [x, y, z, qx, qy, qz, qw, width] in the world frame."""


class GraspPolicy(abc.ABC):
    """Maps RGB-D observations of a scene to a ranked, fixed-size list of grasps of the target."""

    name: str = ""

    @abc.abstractmethod
    def __call__(self, views: Sequence[RGBDView], max_grasps: int = 16, seed: int | None = None) -> np.ndarray:
        """(max_grasps, 8) grasps, best first, NaN rows after the last real grasp."""

    def predict(self, views: Sequence[RGBDView], max_grasps: int = 16, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(grasps (max_grasps, 8), predicted success probability of each row (max_grasps,)).

        A policy without a probabilistic model gives NaN probabilities (the default); the benchmark computes
        calibration (ECE) from the probability of the executed row.
        """
        grasps = np.asarray(self(views, max_grasps, seed), dtype=np.float64)
        return grasps, np.full(len(grasps), np.nan)


def empty_grasps(max_grasps: int) -> np.ndarray:
    """All-NaN (max_grasps, 8) array: 'no grasp' (the world classifies it as Invalid)."""
    return np.full((max_grasps, GRASP_ROW), np.nan)
