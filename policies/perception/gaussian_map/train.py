"""Incremental training of the Gaussian map: initialise from each new view, then optimise with Adam."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch

from activegrasp_env.threads import torch_threads
from activegrasp_env.types import CameraIntrinsics, RGBDView

from .cameras import Cameras, check_view, resample_view
from .config import MapConfig
from .gaussians import GaussianMap, gaussians_from_view
from .backend import render
from .render_output import RenderOutput


class _Adam:
    """Adam over the map's per-Gaussian parameter rows, with per-row step counts (so rows can be added/removed)."""

    def __init__(self, lrs: dict[str, float], betas: tuple[float, float], eps: float):
        self.lrs, self.betas, self.eps = lrs, betas, eps
        self.m: dict[str, torch.Tensor] = {}
        self.v: dict[str, torch.Tensor] = {}
        self.t = torch.zeros(0)

    def resize(self, keep: torch.Tensor, n_new: int, params: dict[str, torch.Tensor]) -> None:
        """Keep the state rows ``keep`` (indices) and append ``n_new`` zero rows."""
        for k, p in params.items():
            if k not in self.m:
                self.m[k] = torch.zeros_like(p)
                self.v[k] = torch.zeros_like(p)
                continue
            z = torch.zeros((n_new,) + tuple(p.shape[1:]), dtype=p.dtype)
            self.m[k] = torch.cat([self.m[k][keep], z])
            self.v[k] = torch.cat([self.v[k][keep], z])
        self.t = torch.cat([self.t[keep], torch.zeros(n_new, dtype=torch.float64)])

    @torch.no_grad()
    def step(self, params: dict[str, torch.Tensor]) -> None:
        """One Adam update of every parameter from its ``.grad``."""
        b1, b2 = self.betas
        self.t += 1
        c1 = 1.0 - b1**self.t
        c2 = 1.0 - b2**self.t
        for k, p in params.items():
            g = p.grad if p.grad is not None else torch.zeros_like(p)
            m, v = self.m[k], self.v[k]
            m.mul_(b1).add_(g, alpha=1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            shape = (-1,) + (1,) * (p.ndim - 1)
            mh = m / c1.to(p.dtype).reshape(shape)
            vh = v / c2.to(p.dtype).reshape(shape)
            p.sub_(self.lrs[k] * mh / (vh.sqrt() + self.eps))


def _ssim(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean SSIM of two (H, W, 3) images with an 11x11 Gaussian window (sigma 1.5)."""
    x, y = a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None]
    r = torch.arange(11, dtype=a.dtype) - 5
    g1 = torch.exp(-(r**2) / (2 * 1.5**2))
    g1 = g1 / g1.sum()
    win = (g1[:, None] * g1[None, :]).expand(3, 1, 11, 11).contiguous()
    f = lambda t: torch.nn.functional.conv2d(t, win, padding=5, groups=3)  # noqa: E731
    mx, my = f(x), f(y)
    sxx, syy, sxy = f(x * x) - mx**2, f(y * y) - my**2, f(x * y) - mx * my
    c1, c2 = 0.01**2, 0.03**2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx**2 + my**2 + c1) * (sxx + syy + c2))
    return s.mean()


@dataclass
class _TrainView:
    view: RGBDView
    cams: Cameras
    rgb: torch.Tensor
    depth: torch.Tensor
    valid: torch.Tensor
    mask: torch.Tensor


@dataclass
class UpdateStats:
    """What one ``add_view`` did."""

    seconds: float
    """Wall time of the update (initialisation + optimisation)."""
    added: int
    """Gaussians created from the new view."""
    num_gaussians: int
    """Map size after the update."""
    final_loss: float
    """Total loss of the last optimisation step."""
    losses: list[float] = field(default_factory=list)
    """Total loss per step."""


class GaussianMapper:
    """Owns a GaussianMap and updates it after every new RGB-D view."""

    def __init__(self, config: MapConfig = MapConfig(), dtype: torch.dtype = torch.float32):
        self.config = config
        if config.render.backend == "numba":
            from .raster_numba import warm_up

            warm_up()  # once per process: loads the compiled kernels (compiles them on a machine's first run)
        self.dtype = dtype
        self.map = GaussianMap.empty(dtype)
        self.views: list[_TrainView] = []
        self.step_count = 0
        tc = config.train
        self._gen = torch.Generator().manual_seed(tc.seed)
        self._adam = _Adam(
            {"means": tc.lr_means, "log_scales": tc.lr_log_scales, "opacity_logits": tc.lr_opacity,
             "sh0": tc.lr_sh0, "semantic_logits": tc.lr_semantic},
            tc.adam_betas, tc.adam_eps,
        )
        self._adam.resize(torch.zeros(0, dtype=torch.long), 0, self.map.params())
        self._grad_acc = torch.zeros(0, dtype=dtype)
        self._grad_cnt = torch.zeros(0, dtype=dtype)

    @property
    def taken_views(self) -> list[RGBDView]:
        """The views added so far, at training resolution."""
        return [v.view for v in self.views]

    # ------------------------------------------------------------------ public API
    def add_view(self, view: RGBDView, steps: int | None = None) -> UpdateStats:
        """Add an RGB-D view: create Gaussians where the map does not explain it, then optimise."""
        if not isinstance(view, RGBDView):
            raise TypeError(f"expected an RGBDView, got {type(view).__name__}")
        check_view(view)
        tc = self.config.train
        t0 = time.perf_counter()
        with torch_threads(tc.num_threads, tc.deterministic):
            tv = self._prepare(view)
            added = self._initialise_from(tv)
            self.views.append(tv)
            losses = self._optimise(tc.steps_per_view if steps is None else steps)
        return UpdateStats(time.perf_counter() - t0, added, len(self.map), losses[-1] if losses else math.nan, losses)

    def add_views(self, views: Sequence[RGBDView]) -> list[UpdateStats]:
        """``add_view`` for each view in order."""
        if len(views) == 0:
            raise ValueError("need at least one view")
        return [self.add_view(v) for v in views]

    @torch.no_grad()
    def render(self, pose: np.ndarray, intrinsics: CameraIntrinsics) -> RenderOutput:
        """Render the current map at a world-from-camera pose (no gradient)."""
        return render(self.map.detach(), Cameras.from_poses(pose, intrinsics, self.dtype), self.config.render)

    # ------------------------------------------------------------------ internals
    def _prepare(self, view: RGBDView) -> _TrainView:
        v = resample_view(view, self.config.train.train_width)
        depth = torch.as_tensor(np.asarray(v.depth, dtype=np.float32)).to(self.dtype)
        valid = torch.isfinite(depth)
        return _TrainView(
            v, Cameras.from_views([v], self.dtype),
            torch.as_tensor(np.asarray(v.rgb)).to(self.dtype) / 255.0,
            torch.where(valid, depth, torch.zeros_like(depth)), valid,
            torch.as_tensor(np.asarray(v.target_mask, dtype=bool)),
        )

    def _initialise_from(self, tv: _TrainView) -> int:
        tc = self.config.train
        select = None
        if len(self.map) > 0:
            with torch.no_grad():
                out = render(self.map.detach(), tv.cams, self.config.render)
            acc = out.alpha[0]
            dn = out.normalized_depth(tc.new_view_alpha_threshold)[0]
            obs = torch.where(tv.valid, tv.depth, torch.full_like(tv.depth, math.inf))
            select = ((acc < tc.new_view_alpha_threshold) | (obs < dn - tc.new_view_depth_margin)).numpy()
        new = gaussians_from_view(
            tv.view, select, tc.init_stride, tc.target_init_stride, tc.init_opacity, tc.init_scale_factor,
            tc.semantic_init_logit, self.dtype,
        )
        room = max(0, tc.max_gaussians - len(self.map))
        if len(new) > room:  # deterministic, evenly spread subsample
            idx = torch.linspace(0, len(new) - 1, room).round().long() if room > 0 else torch.zeros(0, dtype=torch.long)
            new = new.select(idx)
        self._replace(torch.arange(len(self.map)), new)
        return len(new)

    def _replace(self, keep: torch.Tensor, new: GaussianMap) -> None:
        """Keep the Gaussians ``keep`` (indices, in order) and append ``new``; Adam state follows."""
        self.map = GaussianMap.concat(self.map.select(keep), new)
        self.map.requires_grad_(True)
        self._adam.resize(keep, len(new), self.map.params())
        z = torch.zeros(len(new), dtype=self.dtype)
        self._grad_acc = torch.cat([self._grad_acc[keep], z])
        self._grad_cnt = torch.cat([self._grad_cnt[keep], z])

    def _loss(self, tv: _TrainView) -> torch.Tensor:
        tc = self.config.train
        out = render(self.map, tv.cams, self.config.render)
        rgb, dep, sem, acc = out.rgb[0], out.depth[0], out.semantic[0], out.alpha[0]
        valid = tv.valid
        nv = valid.sum().clamp_min(1)
        vf = valid.to(self.dtype)
        loss = tc.w_rgb * ((rgb - tv.rgb).abs().sum(-1) * vf).sum() / (3 * nv)
        if tc.w_ssim > 0:
            loss = loss + tc.w_ssim * (1.0 - _ssim(rgb * vf[..., None], tv.rgb * vf[..., None]))
        # |sum_k w_k (z_k - d)| = |D - alpha d|: unbiased when alpha < 1 (|D - d| would push Gaussians back)
        loss = loss + tc.w_depth * ((dep - acc * tv.depth).abs() * vf).sum() / nv
        p = sem.clamp(1e-5, 1 - 1e-5)
        m = tv.mask.to(self.dtype)
        bce = -(m * torch.log(p) + (1 - m) * torch.log1p(-p))
        loss = loss + tc.w_semantic * (bce * vf).sum() / nv
        loss = loss + tc.w_alpha * (acc - vf).abs().mean()
        return loss

    def _optimise(self, steps: int) -> list[float]:
        tc = self.config.train
        losses = []
        params = self.map.params()
        for _ in range(steps):
            if len(self.map) == 0:
                break
            newest = len(self.views) - 1
            r = torch.rand((), generator=self._gen).item()
            j = newest if r < tc.new_view_probability else int(torch.randint(len(self.views), (), generator=self._gen))
            for p in params.values():
                p.grad = None
            loss = self._loss(self.views[j])
            loss.backward()
            gm = self.map.means.grad
            if gm is not None:
                gn = gm.norm(dim=1)
                self._grad_acc += gn
                self._grad_cnt += (gn > 0).to(self.dtype)
            self._adam.step(params)
            losses.append(float(loss.detach()))
            self.step_count += 1
            if tc.densify_every > 0 and self.step_count % tc.densify_every == 0:
                self._densify_and_prune()
                params = self.map.params()
        return losses

    @torch.no_grad()
    def _densify_and_prune(self) -> None:
        tc = self.config.train
        g = self.map
        n = len(g)
        op, sc = torch.sigmoid(g.opacity_logits), g.log_scales.exp()
        alive = (op >= tc.prune_opacity) & (sc <= tc.prune_scale)
        avg = torch.where(self._grad_cnt > 0, self._grad_acc / self._grad_cnt.clamp_min(1), torch.zeros_like(self._grad_acc))
        avg = torch.where(alive, avg, torch.full_like(avg, -1.0))
        n_alive = int(alive.sum())
        k = min(int(tc.densify_fraction * n_alive), max(0, tc.max_gaussians - n_alive))
        chosen = torch.zeros(n, dtype=torch.bool)
        if k > 0:
            top = torch.argsort(avg, descending=True, stable=True)[:k]
            top = top[avg[top] > 0]
            chosen[top] = True
        split = chosen & (sc > tc.split_scale)
        clone = chosen & ~split
        keep = torch.nonzero(alive & ~split).squeeze(1)
        si = torch.nonzero(split).squeeze(1)
        ci = torch.nonzero(clone).squeeze(1)
        parts = []
        if len(ci):
            parts.append(g.select(ci))
        if len(si):
            for _ in range(2):
                child = g.select(si)
                dirn = torch.randn(len(si), 3, generator=self._gen, dtype=self.dtype)
                child.means += dirn * sc[si, None]
                child.log_scales -= math.log(1.6)
                parts.append(child)
        new = GaussianMap.empty(self.dtype)
        for p in parts:
            new = GaussianMap.concat(new, p)
        self._replace(keep, new)
        self._grad_acc.zero_()
        self._grad_cnt.zero_()


__all__ = ["GaussianMapper", "UpdateStats"]
