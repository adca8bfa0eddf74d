"""The compiled neighbour pooling of the energy network against its PyTorch form (values and gradients)."""
import numpy as np
import pytest
import torch

from policies.grasping.ebm import network
from policies.grasping.ebm.pooling import pool


def _torch_pool(w, h, idx):
    B, N, H = h.shape
    flat = (idx + N * torch.arange(B)[:, None, None]).reshape(-1)
    return (w[..., None, :] @ h.reshape(B * N, H).index_select(0, flat).view(*idx.shape, H))[..., 0, :]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_kernel_matches_torch(dtype):
    g = torch.Generator().manual_seed(0)
    B, Q, K, N, H = 2, 37, 5, 23, 7
    h = torch.randn(B, N, H, generator=g, dtype=dtype)
    idx = torch.randint(N, (B, Q, K), generator=g)
    w1 = torch.rand(B, Q, K, generator=g, dtype=dtype, requires_grad=True)
    w2 = w1.detach().clone().requires_grad_(True)
    up = torch.randn(B, Q, H, generator=g, dtype=dtype)
    a, b = pool(w1, h, idx), _torch_pool(w2, h, idx)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    assert torch.allclose(a, b, atol=tol, rtol=0)
    (a * up).sum().backward()
    (b * up).sum().backward()
    assert torch.allclose(w1.grad, w2.grad, atol=tol * 10, rtol=0)


def test_kernel_gradient_finite_differences():
    g = torch.Generator().manual_seed(1)
    h = torch.randn(1, 9, 4, generator=g, dtype=torch.float64)
    idx = torch.randint(9, (1, 6, 3), generator=g)
    w = torch.rand(1, 6, 3, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda w_: pool(w_, h, idx), (w,))


def test_features_needing_gradients_use_torch():
    """Training differentiates through the scene features (and twice through the energy): the PyTorch form."""
    h = torch.randn(1, 9, 4, dtype=torch.float64, requires_grad=True)
    idx = torch.randint(9, (1, 6, 3))
    w = torch.rand(1, 6, 3, dtype=torch.float64, requires_grad=True)
    out = pool(w, h, idx)
    assert out.grad_fn is not None and "Function" not in type(out.grad_fn).__name__
    (gh,) = torch.autograd.grad(out.sum(), h, create_graph=True)
    assert gh.shape == h.shape


def test_model_energy_and_gradient_agree(monkeypatch):
    """A model's Langevin-step quantities (energy, twist gradient) with the kernel and without it."""
    torch.manual_seed(0)
    model = __import__("policies.grasping.ebm.model", fromlist=["GraspEnergyModel"]).GraspEnergyModel()
    model.eval()
    pts = torch.cat([torch.randn(1, 300, 3) * 0.05, (torch.rand(1, 300, 1) > 0.5).float()], -1)
    with torch.no_grad():
        scene = model.encode(pts)
    T = torch.eye(4).repeat(1, 64, 1, 1)
    T[..., :3, 3] = torch.randn(1, 64, 3) * 0.03
    width = torch.full((1, 64), 0.08)
    E1, g1 = model.energy_and_grad(scene, T, width, 0.1)
    monkeypatch.setattr(network, "pool", _torch_pool)
    E2, g2 = model.energy_and_grad(scene, T, width, 0.1)
    assert torch.allclose(E1, E2, atol=1e-5) and torch.allclose(g1, g2, atol=1e-4 * max(1.0, float(g2.abs().max())))
    assert np.isfinite(g1.numpy()).all()
