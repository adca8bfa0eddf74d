"""Annealed Langevin dynamics on SE(3) for the success energy E_S.

    g_{k-1} = g_k exp(-a_k^2 dE/dg + a_k eps),   a_k = step_scale * sigma_k

over a decreasing noise schedule (``sigma(k)`` of :mod:`.losses`), then a few noise-free refinement steps
at the smallest level. Twists are in the scaled coordinates the model is trained in (translation divided
by ``translation_scale``). Initial grasps are drawn around the target's points (see :func:`initial_grasps`).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from . import se3
from .losses import sigma_of


@dataclass(frozen=True)
class SamplerConfig:
    """Annealed Langevin sampling."""

    num_grasps: int = 512
    """Grasps sampled per scene."""
    levels: int = 20
    """Noise levels from k = 1 down to ``k_min``."""
    k_min: float = 0.005
    """Smallest diffusion time of the schedule."""
    steps_per_level: int = 2
    """Langevin steps at each noise level."""
    step_scale: float = 1.0
    """a_k = step_scale * sigma_k (on a known two-well energy, 1.0 reaches both modes within 3 mm median; 0.5
    stays 2 cm away after the same 20 levels: ``tests/test_ebm.py``)."""
    refine_steps: int = 5
    """Noise-free gradient steps at the smallest level."""
    translation_scale: float = 0.1
    """Metres per unit of the twist's translation part (the model's training coordinates)."""
    init_radius: float = 0.08
    """Initial grasp centres: a target point plus a N(0, init_radius / 2) offset per axis."""
    width: float = 0.08
    """Opening of sampled grasps, metres (the hand opens fully before closing)."""
    antithetic: bool = False
    """Antithetic pairs: grasps 2i and 2i + 1 start from the same pose and take opposite Langevin noise (a variance
    reduction tried for ActiveGrasp's gradient, ``experiments/gain_noise``; off for the grasp policies)."""


def initial_grasps(points: torch.Tensor, n: int, cfg: SamplerConfig, generator: torch.Generator | None = None) -> torch.Tensor:
    """(B, n, 4, 4) random poses centred near random target points of ``points`` (B, N, 4)."""
    B = points.shape[0]
    if cfg.antithetic:
        if n % 2:
            raise ValueError(f"antithetic sampling needs an even number of grasps, got {n}")
        half = initial_grasps(points, n // 2, _plain(cfg), generator)
        return half.repeat_interleave(2, dim=1)
    out = []
    for b in range(B):
        tgt = points[b, points[b, :, 3] > 0.5, :3]
        if len(tgt) == 0:
            tgt = points[b, :, :3]
        idx = torch.randint(len(tgt), (n,), generator=generator)
        centre = tgt[idx] + torch.randn((n, 3), generator=generator, dtype=points.dtype) * cfg.init_radius / 2
        q = torch.randn((n, 4), generator=generator, dtype=points.dtype)
        T = torch.zeros((n, 4, 4), dtype=points.dtype)
        T[:, :3, :3] = se3.quat_to_matrix(q)
        T[:, :3, 3] = centre
        T[:, 3, 3] = 1.0
        out.append(T)
    return torch.stack(out)


def langevin(model, scene: dict, T: torch.Tensor, cfg: SamplerConfig = SamplerConfig(),
             generator: torch.Generator | None = None, which: int = 0) -> torch.Tensor:
    """Run the annealed chain from poses T (B, G, 4, 4); returns the final poses (detached)."""
    width = torch.full(T.shape[:2], cfg.width, dtype=T.dtype)
    scale = torch.tensor([cfg.translation_scale] * 3 + [1.0] * 3, dtype=T.dtype)
    ks = torch.linspace(1.0, cfg.k_min, cfg.levels)
    T = T.detach()
    for k in ks:
        sigma = float(sigma_of(k))
        a = cfg.step_scale * sigma
        for _ in range(cfg.steps_per_level):
            _, g = model.energy_and_grad(scene, T, width, sigma, which, cfg.translation_scale)
            eps = _noise(g.shape, generator, T.dtype, cfg.antithetic)
            T = (T @ se3.exp((-(a ** 2) * g + a * eps) * scale)).detach()
    sigma = float(sigma_of(cfg.k_min))
    a = cfg.step_scale * sigma
    for _ in range(cfg.refine_steps):
        _, g = model.energy_and_grad(scene, T, width, sigma, which, cfg.translation_scale)
        T = (T @ se3.exp(-(a ** 2) * g * scale)).detach()
    return T


def _plain(cfg: SamplerConfig) -> SamplerConfig:
    import dataclasses

    return dataclasses.replace(cfg, antithetic=False)


def _noise(shape, generator, dtype, antithetic: bool) -> torch.Tensor:
    """Standard normal Langevin noise (B, G, 6); antithetic: pairs (2i, 2i + 1) get eps and -eps."""
    if not antithetic:
        return torch.randn(shape, generator=generator, dtype=dtype)
    half = torch.randn((shape[0], shape[1] // 2, *shape[2:]), generator=generator, dtype=dtype)
    return torch.stack([half, -half], dim=2).reshape(shape)
