"""The ActiveGrasp information gain of candidate views (paper Sec. 3.2, Eq. 8-10), from a Gaussian map and a
calibrated grasp model.

With the map parameters w, H_D the diagonal precision of the map given the views taken, H_x the diagonal
Fisher of candidate x and eta(w) the grasp entropy (:mod:`.grasp_entropy`), the Gaussian approximation of
the map posterior and nabla^2 eta ~ grad_eta grad_eta^T + lambda I give

    I(x) = 1/2 sum_j (grad_eta_j^2 + lambda) (1 / H_D,j - 1 / (H_D,j + H_x,j)),

the expected reduction, by the view x, of the posterior uncertainty of the grasp entropy (the uncertainty of
the calibrated grasp distribution). j runs over **every** map parameter (means, log-scales, opacities, colours,
semantics); grad_eta is non-zero on the means of the Gaussians the grasp model reads (its input points are
those means), so the lambda term alone speaks for the rest. As in the FisherRF score, Gaussians that no taken
view constrains (``precision["constrained"] == 0``) are left out, instead of letting 1 / lambda dominate.

grad_eta comes from ``num_grasps`` grasps sampled from the model's E_S by annealed Langevin dynamics on the
map's grasp points (held fixed), then one backward pass through p_S at those grasps to the means
(:func:`.grasp_entropy.entropy_gradient_objective`, with the corrected sign).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from activegrasp_env.naming import did_you_mean

from ..grasping.ebm.losses import sigma_of
from ..grasping.ebm.sampler import SamplerConfig, initial_grasps, langevin
from ..perception.gaussian_map.config import FisherConfig, PointsConfig
from ..perception.gaussian_map.fisher import candidate_fisher, training_precision
from ..perception.gaussian_map.gaussians import PARAM_NAMES
from ..perception.gaussian_map.points import grasp_points
from .grasp_entropy import bernoulli_entropy, entropy_gradient_objective, fold_gradients, unbiased_square


GRADIENT_SQUARES = ("squared", "split")
"""Estimates of grad_eta_j^2 (:attr:`GainConfig.gradient_square`)."""


@dataclass(frozen=True)
class GainConfig:
    """Settings of the ActiveGrasp information gain."""

    hessian_lambda: float = 1e-4
    """lambda of nabla^2 eta ~ grad_eta grad_eta^T + lambda I (the paper's best value)."""
    fisher: FisherConfig = field(default_factory=FisherConfig.activegrasp)
    """Channels, parameters and resolutions of H_D and H_x (RGB + depth, every parameter)."""
    points: PointsConfig = field(default_factory=PointsConfig)
    """How the grasp model's input points are drawn from the map."""
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    """Langevin sampling of the grasps that estimate grad_eta (512 by default)."""
    gradient_square: str = "squared"
    """How grad_eta_j^2 is estimated from the sampled grasps: ``"squared"`` squares the whole batch's gradient
    (biased upward by its own variance, the paper's and the reference code's estimate); ``"split"`` multiplies the
    gradients of two independent half batches, entry by entry (unbiased; :func:`.grasp_entropy.half_batch_gradients`),
    and reports their cosine as ``half_cosine``."""
    gradient_folds: int = 2
    """With ``"split"``: the number k of disjoint folds the grasps are split into; grad_eta_j^2 is the U-statistic
    over the folds' gradients (:func:`.grasp_entropy.unbiased_square`; k = 2 is the half-batch product). More folds
    cost one backward pass each and lower the estimate's variance by up to sqrt(2) in standard deviation."""
    energy_scale: float = 1.0
    """The sampled grasps are taken as drawn from exp(-energy_scale * E_S) in the gradient estimator (E_S = -log of
    the uncalibrated p_S). The Langevin step of :mod:`policies.grasping.ebm.sampler` (drift a^2 grad E_S, noise a)
    is the Euler step of a diffusion whose stationary law is exp(-2 E_S), so 2.0 is what the sampler targets
    (before its noise-free refinement steps); 1.0, the value the paper's derivation assumes, is kept for the
    ``activegrasp`` rows already recorded."""
    lambda_parameters: tuple[str, ...] | None = None
    """The map parameters the lambda I term runs over: None for every one (the paper's form, the default), or
    a subset of ``PARAM_NAMES``. On our maps the opacity logits' term outweighs the grasp term by about six
    orders of magnitude (their precision is tiny where opacities saturate), so with every parameter the
    ranking is the lambda term's alone and the grasp model has no say (``python -m experiments.gain_terms``,
    ``docs/views/activegrasp.md``); ``("means",)`` keeps lambda only where grad_eta lives."""

    @staticmethod
    def reference(**overrides) -> "GainConfig":
        """The form the authors' reference code computes, not the printed Eq. 9: I(x) = 1/2 sum over the means of
        grad_eta_j^2 (1/(H_D,j + lambda) - 1/(H_D,j + H_x,j + lambda)), i.e. no lambda term in the grasp Hessian,
        lambda = 1e-4 as the prior precision of H_D, the Fisher of the means only (RGB + depth) and no visibility
        mask; with our corrected sign of grad_eta, by default the unbiased ``"split"`` estimate of its square, and
        ``energy_scale=2``, the distribution the Langevin sampler actually targets."""
        base = {"hessian_lambda": 0.0, "gradient_square": "split", "energy_scale": 2.0,
                "fisher": FisherConfig.activegrasp(all_params=False, prior_precision=1e-4, min_visibility=0.0)}
        return GainConfig(**{**base, **overrides})

    def __post_init__(self) -> None:
        if not (isinstance(self.energy_scale, (int, float)) and self.energy_scale > 0):
            raise ValueError(f"energy_scale must be a number > 0, got {self.energy_scale!r}")
        if not isinstance(self.gradient_folds, int) or isinstance(self.gradient_folds, bool) or self.gradient_folds < 2:
            raise ValueError(f"gradient_folds must be an integer >= 2, got {self.gradient_folds!r}")
        if self.gradient_square not in GRADIENT_SQUARES:
            raise ValueError(f"gradient_square must be one of {list(GRADIENT_SQUARES)}, got {self.gradient_square!r}"
                             f"{did_you_mean(str(self.gradient_square), GRADIENT_SQUARES)}")
        if self.lambda_parameters is None:
            return
        if isinstance(self.lambda_parameters, str) or not self.lambda_parameters:
            raise ValueError(f"lambda_parameters must be None or a non-empty tuple of {list(PARAM_NAMES)}, "
                             f"got {self.lambda_parameters!r}")
        for name in self.lambda_parameters:
            if name not in PARAM_NAMES:
                raise ValueError(f"lambda_parameters: unknown map parameter {name!r}"
                                 f"{did_you_mean(str(name), PARAM_NAMES)}; allowed: {list(PARAM_NAMES)}")


def model_points(gmap, cfg: PointsConfig, means: torch.Tensor) -> tuple[torch.Tensor, object]:
    """(1024, 4) model input points ``[x y z l]`` from the map, differentiable w.r.t. ``means``, and the GraspPoints."""
    gp = grasp_points(gmap, cfg)
    fg = means[gp.foreground_index]
    bg = means[gp.background_index] if len(gp.background_index) else gp.centre.to(means.dtype)[None].expand(len(fg), 3)
    pts = torch.cat([torch.cat([fg, torch.ones_like(fg[:, :1])], 1), torch.cat([bg, torch.zeros_like(bg[:, :1])], 1)], 0)
    return pts, gp


def entropy_gradient(model, gmap, cfg: GainConfig = GainConfig(), seed: int = 0) -> tuple[torch.Tensor, dict]:
    """(grad_eta w.r.t. the means (N, 3), info) with info = {eta, mean p_S, timings}; with
    ``cfg.gradient_square == "split"`` also info["g2"], the unbiased half-batch product estimate of grad_eta^2
    (N, 3) (the U-statistic over ``cfg.gradient_folds`` folds), and info["half_cosine"], the cosine between the
    gradients of the first and the second half of the folds."""
    t0 = time.perf_counter()
    means = gmap.means.detach().to(torch.float32).clone().requires_grad_(True)
    pts, _ = model_points(gmap, cfg.points, means)
    gen = torch.Generator().manual_seed(int(seed))
    with torch.no_grad():
        fixed = pts.detach()[None]
        scene0 = model.encode(fixed)
    T = initial_grasps(fixed, cfg.sampler.num_grasps, cfg.sampler, gen)
    T = langevin(model, scene0, T, cfg.sampler, gen)
    t1 = time.perf_counter()
    scene = model.encode(pts[None])
    width = torch.full(T.shape[:2], cfg.sampler.width)
    sigma = float(sigma_of(cfg.sampler.k_min))
    log_ps, _ = model.log_probs(scene, T, width, sigma)  # the energy the grasps were sampled from
    calibrated = getattr(model, "calibrated_log_probs", None)
    p_s = calibrated(scene, T, width, sigma)[0].exp()[0] if calibrated else log_ps.exp()[0]
    mapped = getattr(model, "output_calibrator", None)
    if mapped is not None:  # the reported p_S goes through the checkpoint's calibrator too (after ranking, in the policy)
        p_s = mapped.torch(p_s)
    h = bernoulli_entropy(p_s)
    energy = -log_ps[0] if cfg.energy_scale == 1.0 else -cfg.energy_scale * log_ps[0]
    extra: dict = {}
    if cfg.gradient_square == "split":
        folds = fold_gradients(h, energy, means, cfg.gradient_folds)
        grad = folds.mean(0)
        half = cfg.gradient_folds // 2
        g_a, g_b = folds[:half].mean(0), folds[half:].mean(0)
        cos = torch.nn.functional.cosine_similarity(g_a.reshape(1, -1), g_b.reshape(1, -1))[0]
        extra = {"g2": unbiased_square(folds).detach().to(gmap.dtype), "half_cosine": float(cos)}
    else:
        (grad,) = torch.autograd.grad(entropy_gradient_objective(h, energy), means)
    t2 = time.perf_counter()
    return grad.detach().to(gmap.dtype), {"eta": float(h.detach().mean()), "mean_p_success": float(p_s.detach().mean()),
                                          "grasp_sampling": t1 - t0, "grad_eta": t2 - t1, **extra}


def information_gain(candidate: dict[str, torch.Tensor], precision: dict[str, torch.Tensor], grad_means: torch.Tensor,
                     hessian_lambda: float = 1e-4, lambda_parameters: tuple[str, ...] | None = None,
                     g2: torch.Tensor | None = None) -> torch.Tensor:
    """(V,) I(x) for candidate Fishers ``candidate`` (tensors leading with V) given H_D ``precision`` and
    grad_eta on the means (N, 3) (zero on every other parameter); the lambda term over ``lambda_parameters``
    (None: every parameter). ``g2`` (N, 3): an estimate of grad_eta^2 to use instead of ``grad_means ** 2``."""
    mask = precision.get("constrained")
    total = None
    for name in PARAM_NAMES:
        if name not in candidate:
            continue
        hd, hx = precision[name][None], candidate[name]
        reduction = 1.0 / hd - 1.0 / (hd + hx)
        sq = ((grad_means ** 2) if g2 is None else g2)[None] if name == "means" else torch.zeros_like(hd)
        lam = hessian_lambda if lambda_parameters is None or name in lambda_parameters else 0.0
        r = (sq + lam) * reduction
        if mask is not None:
            r = r * (mask[None, :, None] if r.ndim == 3 else mask[None])
        s = 0.5 * r.reshape(r.shape[0], -1).sum(1)
        total = s if total is None else total + s
    if total is None:
        raise ValueError("empty Fisher dictionary")
    return total


def activegrasp_scores(model, gmap, taken_views, candidate_poses: np.ndarray, intrinsics,
                       cfg: GainConfig = GainConfig(), seed: int = 0, render_cfg=None) -> tuple[np.ndarray, dict]:
    """(K,) I(x) of every candidate pose, and timings {grasp_sampling, grad_eta, fisher, gain} plus eta."""
    from ..perception.gaussian_map.config import RenderConfig

    render_cfg = render_cfg or RenderConfig()
    grad, info = entropy_gradient(model, gmap, cfg, seed)
    t0 = time.perf_counter()
    hd = training_precision(gmap, taken_views, cfg.fisher, render_cfg)
    hx = candidate_fisher(gmap, candidate_poses, intrinsics, cfg.fisher, render_cfg)
    t1 = time.perf_counter()
    gain = information_gain(hx, hd, grad, cfg.hessian_lambda, cfg.lambda_parameters, info.pop("g2", None))
    info.update(fisher=t1 - t0, gain=time.perf_counter() - t1)
    return gain.detach().double().numpy(), info
