"""Projection of a Gaussian map into a batch of cameras: the part of the renderer both backends share.

Both rasterisers (``render_torch``, the pure-PyTorch reference, and ``raster_numba``, the compiled kernels)
start from :func:`project`, computed in torch, so autograd chains the screen-space gradients to the map
parameters in either case. Exactly:

* Camera-frame position ``p = R^T (mu - t)`` for the world-from-camera pose ``[R | t]``; the rasterisers
  cull Gaussians with ``z <= near``.
* Pinhole projection ``u = fx x / z + cx``, ``v = fy y / z + cy`` (continuous pixel coordinates;
  pixel (i, j) has its centre at (i + 0.5, j + 0.5)).
* 2D footprint: the simple isotropic approximation ``sigma_2d = f s / z`` per axis, plus the 3DGS
  low-pass dilation: ``Vu = (fx s / z)^2 + d``, ``Vv = (fy s / z)^2 + d`` (axis-aligned; the off-axis
  shear of the full EWA Jacobian is NOT modelled).

:func:`check_map` is the input check both backends run before projecting.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .cameras import Cameras
from .config import RenderConfig
from .gaussians import GaussianMap


@dataclass
class Projection:
    """Per (view, Gaussian) projected quantities, each (V, N)."""

    x: torch.Tensor
    y: torch.Tensor
    z: torch.Tensor
    u: torch.Tensor
    v: torch.Tensor
    var_u: torch.Tensor
    var_v: torch.Tensor


def project(means: torch.Tensor, log_scales: torch.Tensor, cams: Cameras, cfg: RenderConfig) -> Projection:
    """Camera-frame positions, pixel centres and 2D variances of all Gaussians in all views."""
    pose = cams.world_from_cam.to(means.dtype)
    r, t = pose[:, :3, :3], pose[:, :3, 3]
    pc = torch.einsum("vji,vnj->vni", r, means[None] - t[:, None])
    x, y, z = pc.unbind(-1)
    zs = z.clamp_min(cfg.near)  # culled below near anyway; avoids division blow-up
    fx, fy = cams.fx.to(means.dtype)[:, None], cams.fy.to(means.dtype)[:, None]
    u = fx * x / zs + cams.cx.to(means.dtype)[:, None]
    v = fy * y / zs + cams.cy.to(means.dtype)[:, None]
    a = torch.exp(2.0 * log_scales)[None] / zs**2
    return Projection(x, y, z, u, v, fx**2 * a + cfg.dilation_px2, fy**2 * a + cfg.dilation_px2)


def check_map(gmap: GaussianMap) -> None:
    """Raise ValueError if any map parameter is NaN or infinite."""
    for k, t in gmap.params().items():
        if not torch.isfinite(t.detach()).all():
            raise ValueError(f"Gaussian map parameter {k} contains NaN or inf")
