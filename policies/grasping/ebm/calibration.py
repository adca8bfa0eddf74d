"""Scoring a dataset split with a model, and calibration figures (ECE, AP) of its p_S.

``split_scores`` gives p_S of every labelled grasp of a split at the smallest noise level; ``ece`` is the
expected calibration error with equal-width bins (each bin's mean confidence against its accuracy,
weighted by its share of grasps), ``ece_floor`` the ECE a perfectly calibrated model would still show at a
sample size (the estimator's noise floor); ``fit_temperature`` fits the model's temperature on a split by the
negative log-likelihood of the success labels (temperature scaling), the other weights fixed.
"""
from __future__ import annotations

import numpy as np
import torch

from . import se3
from .losses import sigma_of


def ece(conf: np.ndarray, correct: np.ndarray, bins: int = 15) -> float:
    """Expected calibration error over ``bins`` equal-width confidence bins."""
    conf = np.asarray(conf, dtype=np.float64)
    correct = np.asarray(correct, dtype=np.float64)
    if len(conf) == 0:
        return float("nan")
    idx = np.minimum((conf * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        m = idx == b
        if m.any():
            total += m.mean() * abs(conf[m].mean() - correct[m].mean())
    return float(total)


def ece_floor(conf: np.ndarray, bins: int = 15, draws: int = 2000, seed: int = 0) -> tuple[float, float]:
    """(median, 95th percentile) of the ECE that a **perfectly calibrated** model would show at these confidences:
    outcomes drawn as Bernoulli(conf), ``draws`` times. With 15 bins and ~100 grasps this floor is near 0.08, so
    a measured ECE says little below it (ECE is biased upwards at small samples)."""
    conf = np.asarray(conf, dtype=np.float64)
    if len(conf) == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    vals = np.array([ece(conf, rng.random(len(conf)) < conf, bins) for _ in range(draws)])
    return float(np.median(vals)), float(np.quantile(vals, 0.95))


def average_precision(scores: np.ndarray, positive: np.ndarray) -> float:
    """AP by ranking (ties in the given order)."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    pos = np.asarray(positive, dtype=np.float64)[order]
    if pos.sum() == 0:
        return float("nan")
    prec = np.cumsum(pos) / np.arange(1, len(pos) + 1)
    return float((prec * pos).sum() / pos.sum())


@torch.no_grad()
def split_logits(model, dataset, k_min: float = 0.005, max_scenes: int | None = None) -> tuple[torch.Tensor, np.ndarray]:
    """(logits (G, 2) before the temperature, success labels (G,)) of every grasp of the first scenes."""
    sigma = float(sigma_of(k_min))
    out, labels = [], []
    n = len(dataset) if max_scenes is None else min(max_scenes, len(dataset))
    for i in range(n):
        it = dataset[i]
        scene = model.encode(it["points"][None])
        T, w = se3.rows_to_poses(it["grasps"][None])
        out.append(model.net.logits(scene, T, w, sigma)[0])
        labels.append(it["success"].numpy())
    return torch.cat(out), np.concatenate(labels)


def probabilities(logits: torch.Tensor, temperature: float) -> np.ndarray:
    """p_S of logits at a temperature (the model's unnormalised form)."""
    a = logits / temperature
    z = torch.logsumexp(torch.cat([a, torch.full_like(a[:, :1], float(np.log(2.0)))], 1), 1)
    return (a[:, 0] - z).exp().numpy()


def fit_temperature(logits: torch.Tensor, success: np.ndarray, steps: int = 200) -> float:
    """The temperature minimising the success labels' negative log-likelihood under p_S (LBFGS on log T)."""
    y = torch.as_tensor(success, dtype=logits.dtype)
    log_t = torch.zeros((), dtype=logits.dtype, requires_grad=True)
    opt = torch.optim.LBFGS([log_t], lr=0.5, max_iter=steps)

    def closure():
        opt.zero_grad()
        a = logits / log_t.exp()
        z = torch.logsumexp(torch.cat([a, torch.full_like(a[:, :1], float(np.log(2.0)))], 1), 1)
        ls = a[:, 0] - z
        lnot = torch.log1p(-ls.exp().clamp(max=1 - 1e-6))
        loss = -(y * ls + (1 - y) * lnot).mean()
        loss.backward()
        return loss

    opt.step(closure)
    return float(log_t.detach().exp())
