"""The grasp-entropy gradient of the ActiveGrasp information gain, checked against finite differences on a
toy model whose grasp distribution p(g | w) is exact (and the paper's printed sign shown to fail)."""
from __future__ import annotations

import math

import torch

from policies.views.grasp_entropy import bernoulli_entropy, entropy_gradient_objective

GRID = torch.linspace(-8.0, 8.0, 40001, dtype=torch.float64)


def _toy(g: torch.Tensor, w: torch.Tensor):
    """Energy E(g, w) = (g - w0)^2 / (2 s^2), s = exp(w1) (so Z depends on w), and h(p_S(g, w)) with
    p_S = sigmoid(2 g - 1.5 w0 + 0.3) (h depends on w directly as well as through the samples)."""
    s = torch.exp(w[1])
    energy = (g - w[0]) ** 2 / (2 * s ** 2)
    h = bernoulli_entropy(torch.sigmoid(2.0 * g - 1.5 * w[0] + 0.3))
    return h, energy


def _eta(w: torch.Tensor) -> float:
    """eta(w) = E_{p(g|w)}[h] by quadrature on a fixed grid (p normalised numerically)."""
    h, energy = _toy(GRID, w)
    p = torch.exp(-energy)
    return float((p * h).sum() / p.sum())


def _fd(w0: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    out = torch.zeros(2, dtype=torch.float64)
    for j in range(2):
        e = torch.zeros(2, dtype=torch.float64)
        e[j] = eps
        out[j] = (_eta(w0 + e) - _eta(w0 - e)) / (2 * eps)
    return out


def _estimate(w0: torch.Tensor, g: torch.Tensor, weights=None, paper_sign=False) -> torch.Tensor:
    w = w0.clone().requires_grad_(True)
    h, energy = _toy(g, w)
    (grad,) = torch.autograd.grad(entropy_gradient_objective(h, energy, weights, paper_sign), w)
    return grad


def test_estimator_equals_finite_differences_with_exact_expectations():
    w0 = torch.tensor([0.4, -0.3], dtype=torch.float64)
    with torch.no_grad():
        _, energy = _toy(GRID, w0)
    weights = torch.exp(-energy)  # the exact p(g | w0) on the grid
    est = _estimate(w0, GRID, weights)
    fd = _fd(w0)
    assert torch.allclose(est, fd, rtol=1e-5, atol=1e-8), (est, fd)
    wrong = _estimate(w0, GRID, weights, paper_sign=True)
    assert (wrong - fd).abs().max() > 0.1 * fd.abs().max(), (wrong, fd)  # the printed sign is not the gradient


def test_estimator_from_samples_converges():
    w0 = torch.tensor([-0.2, 0.1], dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    g = w0[0] + torch.exp(w0[1]) * torch.randn(400_000, generator=gen, dtype=torch.float64)
    est, fd = _estimate(w0, g), _fd(w0)
    assert torch.allclose(est, fd, rtol=0.03, atol=2e-3), (est, fd)


def test_entropy_and_shape_checks():
    p = torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64)
    h = bernoulli_entropy(p)
    assert torch.isfinite(h).all() and abs(float(h[1]) - math.log(2.0)) < 1e-12
    try:
        entropy_gradient_objective(torch.zeros(3), torch.zeros(4))
    except ValueError as e:
        assert "one shape" in str(e)
    else:
        raise AssertionError("shape mismatch accepted")


def test_half_batch_products_estimate_the_gain_without_bias_and_the_square_does_not():
    """I = 1/2 sum_j grad_eta_j^2 r_j on the toy model, exact grad from finite differences of the quadrature:
    over many batches of exact samples the mean of the half-batch products converges to I, while the squared
    whole-batch gradient overshoots it by its variance (the bias the ``"split"`` estimate removes)."""
    from policies.views.grasp_entropy import half_batch_gradients

    w0 = torch.tensor([0.4, -0.3], dtype=torch.float64)
    r = torch.tensor([1.0, 2.0], dtype=torch.float64)  # the views' variance reductions, fixed
    exact = float(0.5 * (_fd(w0) ** 2 * r).sum())
    gen = torch.Generator().manual_seed(1)
    squared, split = [], []
    for _ in range(1500):
        g = w0[0] + torch.exp(w0[1]) * torch.randn(16, generator=gen, dtype=torch.float64)  # exact p(g | w0)
        w = w0.clone().requires_grad_(True)
        h, energy = _toy(g, w)
        (full,) = torch.autograd.grad(entropy_gradient_objective(h, energy), w, retain_graph=True)
        g_a, g_b = half_batch_gradients(h, energy, w)
        squared.append(float(0.5 * (full ** 2 * r).sum()))
        split.append(float(0.5 * (g_a * g_b * r).sum()))
    sq, sp = torch.tensor(squared), torch.tensor(split)
    se_sq, se_sp = float(sq.std() / math.sqrt(len(sq))), float(sp.std() / math.sqrt(len(sp)))
    assert abs(float(sp.mean()) - exact) < 4 * se_sp, (float(sp.mean()), exact, se_sp)
    assert float(sq.mean()) - exact > 4 * se_sq, (float(sq.mean()), exact, se_sq)


def test_fold_u_statistic_is_unbiased_and_less_noisy_than_the_half_batch_product():
    """The U-statistic over 8 folds (``GainConfig.gradient_folds=8``) also converges to the exact gain on the toy
    model, from the same batches as the half-batch product, with a smaller spread."""
    from policies.views.grasp_entropy import fold_gradients, unbiased_square

    w0 = torch.tensor([0.4, -0.3], dtype=torch.float64)
    r = torch.tensor([1.0, 2.0], dtype=torch.float64)
    exact = float(0.5 * (_fd(w0) ** 2 * r).sum())
    gen = torch.Generator().manual_seed(2)
    two, eight = [], []
    for _ in range(800):
        g = w0[0] + torch.exp(w0[1]) * torch.randn(32, generator=gen, dtype=torch.float64)
        w = w0.clone().requires_grad_(True)
        h, energy = _toy(g, w)
        f8 = fold_gradients(h, energy, w, 8)
        f2 = torch.stack([f8[:4].mean(0), f8[4:].mean(0)])  # the same grasps as two halves
        two.append(float(0.5 * (unbiased_square(f2) * r).sum()))
        eight.append(float(0.5 * (unbiased_square(f8) * r).sum()))
    t2, t8 = torch.tensor(two), torch.tensor(eight)
    se8 = float(t8.std() / math.sqrt(len(t8)))
    assert abs(float(t8.mean()) - exact) < 4 * se8, (float(t8.mean()), exact, se8)
    assert float(t8.std()) < float(t2.std()), (float(t8.std()), float(t2.std()))


def test_fold_gradients_check_their_input():
    import pytest

    from policies.views.grasp_entropy import fold_gradients

    w = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    h, energy = _toy(torch.zeros(10, dtype=torch.float64), w)
    with pytest.raises(ValueError, match="folds must be an integer >= 2"):
        fold_gradients(h, energy, w, 1)
    with pytest.raises(ValueError, match="need at least 12 grasps"):
        fold_gradients(h, energy, w, 6)


def test_half_batch_gradients_need_four_grasps():
    import pytest

    from policies.views.grasp_entropy import half_batch_gradients

    w = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    h, energy = _toy(torch.zeros(3, dtype=torch.float64), w)
    with pytest.raises(ValueError, match="need at least 4 grasps"):
        half_batch_gradients(h, energy, w)
