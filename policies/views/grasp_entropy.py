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


def fold_gradients(h: torch.Tensor, energy: torch.Tensor, inputs: torch.Tensor, folds: int = 2) -> torch.Tensor:
    """(k, *inputs.shape): the gradient estimate of :func:`entropy_gradient_objective` w.r.t. ``inputs`` from each of
    ``k = folds`` disjoint, consecutive folds of ``G // k`` sampled grasps (the remainder is left out).

    Each fold's estimate uses the unbiased sample covariance, so its mean is grad_eta, and the folds are independent
    draws: :func:`unbiased_square` turns them into an unbiased estimate of grad_eta^2. The square of the whole
    batch's estimate is biased upward by its own variance (E[g^2] = grad^2 + Var[g]); with grasp-entropy gradients
    that variance is most of the square.
    """
    if not isinstance(folds, int) or folds < 2:
        raise ValueError(f"folds must be an integer >= 2, got {folds!r}")
    n = len(h) // folds
    if n < 2:
        raise ValueError(f"need at least {2 * folds} grasps to split into {folds} folds of 2 or more, got {len(h)}")
    grads = []
    for a in range(folds):
        s = entropy_gradient_objective(h[a * n:(a + 1) * n], energy[a * n:(a + 1) * n], unbiased=True)
        (g,) = torch.autograd.grad(s, inputs, retain_graph=a < folds - 1)
        grads.append(g)
    return torch.stack(grads)


def unbiased_square(fold_grads: torch.Tensor) -> torch.Tensor:
    """The U-statistic sum_{a != b} g_a g_b / (k (k - 1)) over k independent fold estimates g_a (k, ...), entry by
    entry: an unbiased estimate of grad_eta^2 (for k = 2, the product of the two half-batch gradients). In the
    noise-dominated regime its variance falls from 4 s^4 (k = 2) towards 2 s^4 (k large), s^2 the per-fold-pair
    noise scale, i.e. by up to sqrt(2) in standard deviation at the same number of grasps."""
    k = fold_grads.shape[0]
    total = fold_grads.sum(0)
    return (total * total - (fold_grads * fold_grads).sum(0)) / (k * (k - 1))


def half_batch_gradients(h: torch.Tensor, energy: torch.Tensor, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(g_A, g_B): :func:`fold_gradients` with two folds, the first and the second ``G // 2`` grasps (an odd last
    grasp is left out); ``g_A * g_B`` is an unbiased estimate of grad_eta^2 and their cosine measures the noise."""
    if len(h) // 2 < 2:
        raise ValueError(f"need at least 4 grasps to split into halves of 2 or more, got {len(h)}")
    g = fold_gradients(h, energy, inputs, 2)
    return g[0], g[1]
