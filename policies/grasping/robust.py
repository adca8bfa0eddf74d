"""Ranking grasps by their success probability under small pose errors (an optional post-step of the EBM policy).

The arm does not put the hand exactly where a grasp asks: the planner accepts an approach within
``approach_tolerance`` (1 cm) and the fingers push the object as they close. A grasp whose p_S is high at its exact
pose but falls off within millimetres sits on an edge of the energy landscape (a steep or edge contact, a shallow
hold: two thirds and a fifth of the benchmark's drops, ``experiments/drop_anatomy``); one in a wide basin survives
the error. :func:`robust_scores` estimates each grasp's p_S averaged over ``perturbations`` poses ``T exp(xi)``
with ``xi`` drawn around zero (``translation`` metres and ``rotation_deg`` degrees, standard deviations, in the
grasp's own frame), the unperturbed pose included: a Monte-Carlo estimate of the expected success under that pose
noise. A policy ranks by it (``EBMGraspPolicy(robust=...)``); the p_S it reports stays the model's at the grasp's
own pose, so calibration is unchanged.

Observations only (the model's input points). Deterministic for a seed: the draws come from the policy's generator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class RobustConfig:
    """How grasps are perturbed and how many are scored."""

    perturbations: int = 8
    """Poses per grasp, the grasp's own among them (>= 2)."""
    translation: float = 0.005
    """Standard deviation (m) of the position error along each of the grasp frame's axes."""
    rotation_deg: float = 5.0
    """Standard deviation (degrees) of the orientation error about each of the grasp frame's axes."""
    top: int = 64
    """Only the ``top`` grasps by p_S are re-scored (the rest keep their order after them): the executed grasp is
    nearly always among the first few, and scoring all 512 would cost ``perturbations`` times the ranking."""
    statistic: str = "mean"
    """``mean`` (expected success under the noise) or ``min`` (the worst of the draws)."""

    def __post_init__(self):
        if isinstance(self.perturbations, bool) or not isinstance(self.perturbations, int) or self.perturbations < 2:
            raise ValueError(f"RobustConfig.perturbations must be an int >= 2, got {self.perturbations!r}")
        if isinstance(self.top, bool) or not isinstance(self.top, int) or self.top < 1:
            raise ValueError(f"RobustConfig.top must be an int >= 1, got {self.top!r}")
        for name in ("translation", "rotation_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"RobustConfig.{name} must be a finite number >= 0, got {v!r}")
        if self.statistic not in ("mean", "min"):
            raise ValueError(f"RobustConfig.statistic must be 'mean' or 'min', got {self.statistic!r}")


def perturbed(T: "torch.Tensor", cfg: RobustConfig, gen: "torch.Generator") -> "torch.Tensor":
    """(G, K, 4, 4) poses: each of the (G, 4, 4) grasps ``T`` then ``K - 1`` copies moved by ``exp(xi)`` in its frame."""
    import torch

    from .ebm import se3

    G, K = T.shape[0], cfg.perturbations
    xi = torch.randn((G, K - 1, 6), generator=gen, dtype=torch.float64)
    xi[..., :3] *= cfg.translation
    xi[..., 3:] *= math.radians(cfg.rotation_deg)
    moved = T[:, None].double() @ se3.exp(xi)
    return torch.cat([T[:, None].double(), moved], 1).to(T.dtype)


def robust_scores(p_of: "Callable[[torch.Tensor], torch.Tensor]", T: "torch.Tensor", cfg: RobustConfig,
                  gen: "torch.Generator") -> "torch.Tensor":
    """(G,) the ``cfg.statistic`` of ``p_of`` over each grasp's perturbed poses. ``p_of`` maps (N, 4, 4) poses to
    their (N,) p_S (the same scene and opening)."""
    poses = perturbed(T, cfg, gen)
    G, K = poses.shape[:2]
    p = p_of(poses.reshape(G * K, 4, 4)).reshape(G, K)
    return p.mean(1) if cfg.statistic == "mean" else p.min(1).values
