"""The training losses (paper Eq. 11-14): dual denoising score matching on SE(3), the binned AP loss, SDF L1,
and the variance-exploding noise schedule.

**Noise schedule.** ``sigma(k) = sqrt((s^(2k) - 1) / (2 ln s))`` with ``s = 0.5``, k in (0, 1]: the standard
deviation of the variance-exploding SDE with ``g(t) = s^t``. The paper prints ``(s^(2k) - 1) / ln s``
without the square root and the 2, which is the variance up to a factor 2, not a standard deviation.
"""
from __future__ import annotations

import math

import torch

from . import se3

SIGMA_BASE = 0.5
AP_MAX_K = 0.01
"""The AP loss uses noise levels k < this only (nearly clean grasps)."""


def sigma_of(k: torch.Tensor | float, s: float = SIGMA_BASE) -> torch.Tensor:
    """Noise standard deviation at diffusion time k in (0, 1] (see the module docstring)."""
    k = torch.as_tensor(k, dtype=torch.float32) if not torch.is_tensor(k) else k
    return torch.sqrt((s ** (2 * k) - 1) / (2 * math.log(s)))


def perturb(T: torch.Tensor, sigma: torch.Tensor, translation_scale: float, generator=None) -> tuple[torch.Tensor, torch.Tensor]:
    """(T exp(sigma eps) in scaled twist coordinates, eps) for poses T (..., 4, 4), sigma broadcastable to (...)."""
    eps = torch.randn((*T.shape[:-2], 6), dtype=T.dtype, device=T.device, generator=generator)
    scale = torch.tensor([translation_scale] * 3 + [1.0] * 3, dtype=T.dtype, device=T.device)
    return T @ se3.exp(sigma[..., None] * eps * scale), eps


def dsm_loss(grad_E: torch.Tensor, eps: torch.Tensor, sigma: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Denoising score matching: mean of ``|sigma grad E - eps|^2``.

    The perturbation kernel ``g~ = g exp(sigma eps)`` has score ``-eps / sigma`` at ``g~`` (to first order in the
    twist); the model's score is ``-grad E``; weighting by ``sigma^2`` gives ``|sigma grad E - eps|^2``.
    """
    r = ((sigma[..., None] * grad_E - eps) ** 2).sum(-1)
    if mask is None:
        return r.mean()
    m = mask.to(r.dtype)
    return (r * m).sum() / m.sum().clamp_min(1)


def binned_ap(scores: torch.Tensor, positive: torch.Tensor, bins: int = 20) -> torch.Tensor:
    """Differentiable average precision of ``scores`` in [0, 1] (1-D) for boolean labels ``positive``.

    Each score is shared between its two nearest of ``bins`` evenly spaced bin centres with linear weights
    (a triangular kernel); precision at bin b counts everything at or above b. As the bins get finer than
    the gaps between distinct scores this is the exact AP.
    """
    pos = positive.to(scores.dtype)
    if pos.sum() == 0:
        return scores.sum() * 0.0
    centres = torch.linspace(0.0, 1.0, bins, dtype=scores.dtype, device=scores.device)
    w = torch.relu(1 - (scores[:, None] - centres[None]).abs() * (bins - 1))  # (N, bins)
    h_pos = (w * pos[:, None]).sum(0)
    h_all = w.sum(0)
    cum_pos = torch.flip(torch.cumsum(torch.flip(h_pos, [0]), 0), [0])
    cum_all = torch.flip(torch.cumsum(torch.flip(h_all, [0]), 0), [0])
    precision = cum_pos / cum_all.clamp_min(1e-12)
    return (precision * h_pos).sum() / pos.sum()


def exact_ap(scores: torch.Tensor, positive: torch.Tensor) -> float:
    """Average precision by sorting (ties broken by order): mean precision at each positive's rank."""
    order = torch.argsort(scores, descending=True, stable=True)
    pos = positive[order].to(torch.float64)
    if pos.sum() == 0:
        return float("nan")
    hits = torch.cumsum(pos, 0)
    ranks = torch.arange(1, len(pos) + 1, dtype=torch.float64)
    return float(((hits / ranks) * pos).sum() / pos.sum())


def sdf_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 over the finite targets (NaN marks an unknown signed distance)."""
    ok = torch.isfinite(target)
    if not ok.any():
        return pred.sum() * 0.0
    return (pred[ok] - target[ok]).abs().mean()
