"""Ranking fidelity of the information-gain score: does a candidate resolution rank views as the 128 px reference does?

``ranking_fidelity`` scores every candidate at a test width and at the reference width with the same map,
taken views and settings (H_D at ``FisherConfig.precision_width`` for both), and compares the two rankings:
Spearman's rank correlation, whether the best view is the same, and the overlap of the top 5. It does it for
the two scores of ``docs/gaussian_map.md``: the FisherRF score (``FisherConfig.fisherrf``) and the
grasp-weighted ActiveGrasp score (``FisherConfig.activegrasp`` with ``fisher.grasp_weights``).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from activegrasp_env.types import CameraIntrinsics, RGBDView

from .config import FisherConfig
from .fisher import candidate_fisher, grasp_weights, information_gain, training_precision
from .gaussians import GaussianMap


@dataclass(frozen=True)
class Agreement:
    """How a ranking agrees with the reference ranking."""

    spearman: float
    """Spearman rank correlation of the two score vectors."""
    same_best: bool
    """Whether both pick the same best view."""
    top5: int
    """How many of the reference's 5 best views are among the test's 5 best."""
    best_ratio: float = 1.0
    """The reference's score of the test's best view over the reference's best score (1: the same view or a tie)."""

    def faithful(self, min_spearman: float = 0.95) -> bool:
        """The acceptance rule: Spearman >= ``min_spearman`` and the same best view."""
        return self.spearman >= min_spearman and self.same_best


def agreement(scores: np.ndarray, reference: np.ndarray) -> Agreement:
    """Compare two score vectors over the same candidates."""
    from scipy.stats import spearmanr

    s, r = np.asarray(scores, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    rho = float(spearmanr(s, r).correlation)
    top5 = len(set(np.argsort(-s, kind="stable")[:5].tolist()) & set(np.argsort(-r, kind="stable")[:5].tolist()))
    best = float(np.max(r))
    ratio = float(r[int(np.argmax(s))] / best) if best > 0 else 1.0
    return Agreement(rho, bool(np.argmax(s) == np.argmax(r)), top5, ratio)


def scores(
    gmap: GaussianMap,
    taken: Sequence[RGBDView],
    candidates: np.ndarray,
    intrinsics: CameraIntrinsics,
    width: int,
    points=None,
) -> dict[str, np.ndarray]:
    """{"fisherrf": (V,), "grasp": (V,)} scores of the candidates rendered at ``width``.

    ``points``: the ``points.GraspPoints`` whose foreground Gaussians weight the grasp score (computed with the
    default settings when None).
    """
    if points is None:
        from .points import grasp_points

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            points = grasp_points(gmap)
    out = {}
    for name, preset, weights in (("fisherrf", FisherConfig.fisherrf, None),
                                  ("grasp", FisherConfig.activegrasp, grasp_weights(gmap, points))):
        cfg = preset(candidate_width=width)
        f = candidate_fisher(gmap, candidates, intrinsics, cfg)
        out[name] = information_gain(f, training_precision(gmap, taken, cfg), weights).double().numpy()
    return out


def ranking_fidelity(
    gmap: GaussianMap,
    taken: Sequence[RGBDView],
    candidates: np.ndarray,
    intrinsics: CameraIntrinsics,
    width: int,
    ref_width: int = 128,
    points=None,
) -> dict[str, Agreement]:
    """{"fisherrf": Agreement, "grasp": Agreement} of the scores at ``width`` against those at ``ref_width``."""
    if points is None:
        from .points import grasp_points

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            points = grasp_points(gmap)
    a = scores(gmap, taken, candidates, intrinsics, width, points)
    b = scores(gmap, taken, candidates, intrinsics, ref_width, points)
    return {k: agreement(a[k], b[k]) for k in a}


__all__ = ["Agreement", "agreement", "ranking_fidelity", "scores"]
