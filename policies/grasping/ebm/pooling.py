"""The weighted neighbour pooling of the energy network, ``pooled[q] = sum_k w[q, k] h[idx[q, k]]``, as one
compiled loop for a fixed scene (the Langevin sampler's case).

The plain PyTorch form gathers a (Q, k, hidden) copy of the point features (12 x 512 gripper anchors x 16
neighbours x 128 floats: 50 MB per model evaluation) before a batched product, and its backward reads it
again; the kernel here reads each neighbour's row in place, forward and backward. It is used only when the
point features need no gradient (``h.requires_grad`` false: a scene encoded once, grasps moving); training,
which differentiates through the scene encoder and twice through the energy, keeps the PyTorch form.
``tests/test_ebm_pooling.py`` checks both forms agree, values and gradients.
"""
from __future__ import annotations

import numpy as np
import torch
from numba import njit, prange
from torch.autograd.function import once_differentiable

_JIT = dict(parallel=True, cache=True, fastmath=False, nogil=True)


@njit(**_JIT)
def _forward(w, h, idx, out):  # w (R, k), h (N, H), idx (R, k) flat rows of h, out (R, H)
    R, K = w.shape
    H = h.shape[1]
    for r in prange(R):
        for c in range(H):
            out[r, c] = 0.0
        for k in range(K):
            wk = w[r, k]
            j = idx[r, k]
            for c in range(H):
                out[r, c] += wk * h[j, c]


@njit(**_JIT)
def _grad_w(g, h, idx, gw):  # g (R, H) upstream gradient, gw (R, k)
    R, K = idx.shape
    H = h.shape[1]
    for r in prange(R):
        for k in range(K):
            j = idx[r, k]
            acc = 0.0
            for c in range(H):
                acc += g[r, c] * h[j, c]
            gw[r, k] = acc


class _FixedScenePooling(torch.autograd.Function):
    @staticmethod
    def forward(ctx, w, h, idx):
        wn = w.detach().contiguous().numpy()
        hn = h.detach().contiguous().numpy()
        out = np.empty((wn.shape[0], hn.shape[1]), dtype=hn.dtype)
        _forward(wn, hn, idx, out)
        ctx.save_for_backward(h)
        ctx.idx = idx
        return torch.from_numpy(out)

    @staticmethod
    @once_differentiable
    def backward(ctx, g):
        (h,) = ctx.saved_tensors
        gn = g.detach().contiguous().numpy().astype(h.detach().numpy().dtype, copy=False)
        gw = np.empty(ctx.idx.shape, dtype=gn.dtype)
        _grad_w(gn, h.detach().contiguous().numpy(), ctx.idx, gw)
        return torch.from_numpy(gw), None, None


def pool(w: torch.Tensor, h: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """(B, Q, H) ``sum_k w[b, q, k] h[b, idx[b, q, k]]`` for weights (B, Q, k), features (B, N, H), indices
    (B, Q, k). The compiled kernel when it applies (CPU, float32/64, ``h`` needs no gradient), else PyTorch."""
    B, N, H = h.shape
    if h.requires_grad or h.device.type != "cpu" or w.device.type != "cpu" or h.dtype not in (torch.float32, torch.float64) \
            or w.dtype != h.dtype:
        flat = (idx + N * torch.arange(B, device=idx.device)[:, None, None]).reshape(-1)
        hj = h.reshape(B * N, H).index_select(0, flat).view(*idx.shape, H)
        return (w[..., None, :] @ hj)[..., 0, :]
    flat = (idx + N * torch.arange(B)[:, None, None]).reshape(-1, idx.shape[-1]).numpy().astype(np.int64)
    out = _FixedScenePooling.apply(w.reshape(-1, idx.shape[-1]), h.reshape(B * N, H), flat)
    return out.view(*idx.shape[:-1], H)
