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
                               paper_sign: bool = False, unbiased: bool = False) -> torch.Tensor:
    """Scalar S(w) with grad_w S = E[grad h] - Cov(h, grad E) over the sampled grasps.

    ``h`` (G,): entropy of each grasp's success probability, ``energy`` (G,): the energy E(g, w) whose
    Boltzmann distribution the grasps were drawn from, both as differentiable functions of w at fixed grasps.
    ``weights`` (G,) (default uniform, normalised here): importance or quadrature weights of the grasps.
    ``paper_sign=True`` gives the paper's printed (wrong) estimator E[grad h] - E[h grad E] - E[h] E[grad E];
    it exists only so the tests can show that it fails. ``unbiased=True`` (uniform weights only) scales the
    covariance by G / (G - 1), the unbiased sample covariance, so the estimate's mean is grad eta exactly (the
    default divides by G, biased by -Cov / G: negligible at 512 grasps, not at a handful).
    """
    if h.shape != energy.shape or h.ndim != 1:
        raise ValueError(f"h and energy must be (G,) tensors of one shape, got {tuple(h.shape)} and {tuple(energy.shape)}")
    w = torch.full_like(h, 1.0 / len(h)) if weights is None else weights / weights.sum()
    hd = h.detach()
    h_mean = (w * hd).sum()
    centred = hd + h_mean if paper_sign else hd - h_mean
    if unbiased:
        if weights is not None or len(h) < 2:
            raise ValueError("unbiased=True needs uniform weights and at least 2 grasps")
        centred = centred * (len(h) / (len(h) - 1))
    return (w * h).sum() - (w * centred * energy).sum()


def half_batch_gradients(h: torch.Tensor, energy: torch.Tensor, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(g_A, g_B): the gradient estimate of :func:`entropy_gradient_objective` w.r.t. ``inputs`` from each half of
    the sampled grasps (the first and the second ``G // 2``; an odd last grasp is left out).

    Each half's estimate uses the unbiased sample covariance, so its mean is grad_eta; the halves are independent
    draws, so ``g_A * g_B`` is an **unbiased** estimate of grad_eta^2, entry by entry,
    where the square of the whole batch's estimate is biased upward by its own variance (E[g^2] = grad^2 +
    Var[g]); with grasp-entropy gradients that variance is most of the square. Their cosine measures the noise.
    """
    n = len(h) // 2
    if n < 2:
        raise ValueError(f"need at least 4 grasps to split into halves of 2 or more, got {len(h)}")
    s_a = entropy_gradient_objective(h[:n], energy[:n], unbiased=True)
    s_b = entropy_gradient_objective(h[n:2 * n], energy[n:2 * n], unbiased=True)
    (g_a,) = torch.autograd.grad(s_a, inputs, retain_graph=True)
    (g_b,) = torch.autograd.grad(s_b, inputs)
    return g_a, g_b
