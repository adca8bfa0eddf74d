"""The grasp entropy eta(w) of the ActiveGrasp information gain and its gradient (paper Sec. 3.2, Eq. 8-10).

With map parameters w, grasps distributed as p(g | w) = exp(-E(g, w)) / Z(w) and h the Bernoulli entropy of
the success probability,

    eta(w) = E_{p(g|w)}[ h(p_S(g, w)) ].

Differentiating under the expectation, with grad log p = -grad E - grad log Z = -grad E + E_p[grad E],

    grad eta = E[grad h] + E[h grad log p] = E[grad h] - E[h grad E] + E[h] E[grad E]
             = E[grad h] - Cov(h, grad E).

**The paper prints the last term of the first line with a minus sign (and its reference code follows it):
that is a sign error.** ``tests/test_grasp_entropy.py`` checks this estimator against central finite
differences of eta on a toy model whose p(g | w) is exact, and shows that the printed sign fails the check.

:func:`entropy_gradient_objective` turns a batch of grasps sampled from p(g | w) into a scalar whose gradient
w.r.t. w *is* the estimator, so one backward pass gives grad eta for every map parameter at once.
"""
from __future__ import annotations

import torch

EPS = 1e-6


def bernoulli_entropy(p: torch.Tensor) -> torch.Tensor:
    """h(p) = -p log p - (1 - p) log(1 - p) in nats (p clamped to [1e-6, 1 - 1e-6])."""
    p = p.clamp(EPS, 1.0 - EPS)
    return -(p * torch.log(p) + (1.0 - p) * torch.log1p(-p))


def entropy_gradient_objective(h: torch.Tensor, energy: torch.Tensor, weights: torch.Tensor | None = None,
                               paper_sign: bool = False) -> torch.Tensor:
    """Scalar S(w) with grad_w S = E[grad h] - Cov(h, grad E) over the sampled grasps.

    ``h`` (G,): entropy of each grasp's success probability, ``energy`` (G,): the energy E(g, w) whose
    Boltzmann distribution the grasps were drawn from, both as differentiable functions of w at fixed grasps.
    ``weights`` (G,) (default uniform, normalised here): importance or quadrature weights of the grasps.
    ``paper_sign=True`` gives the paper's printed (wrong) estimator E[grad h] - E[h grad E] - E[h] E[grad E];
    it exists only so the tests can show that it fails.
    """
    if h.shape != energy.shape or h.ndim != 1:
        raise ValueError(f"h and energy must be (G,) tensors of one shape, got {tuple(h.shape)} and {tuple(energy.shape)}")
    w = torch.full_like(h, 1.0 / len(h)) if weights is None else weights / weights.sum()
    hd = h.detach()
    h_mean = (w * hd).sum()
    centred = hd + h_mean if paper_sign else hd - h_mean
    return (w * h).sum() - (w * centred * energy).sum()
