"""Differentiable pure-PyTorch rasteriser of isotropic Gaussians (front-to-back alpha compositing).

The renderer, exactly as implemented (the Fisher module differentiates this definition):

* Camera-frame position ``p = R^T (mu - t)`` for the world-from-camera pose ``[R | t]``; Gaussians
  with ``z <= near`` are culled.
* Pinhole projection ``u = fx x / z + cx``, ``v = fy y / z + cy`` (continuous pixel coordinates;
  pixel (i, j) has its centre at (i + 0.5, j + 0.5)).
* 2D footprint: the simple isotropic approximation ``sigma_2d = f s / z`` per axis, plus the 3DGS
  low-pass dilation: ``Vu = (fx s / z)^2 + d``, ``Vv = (fy s / z)^2 + d`` (axis-aligned; the off-axis
  shear of the full EWA Jacobian is NOT modelled).
* Per pair (pixel, Gaussian): ``alpha = min(alpha_max, o * exp(-q / 2))`` with
  ``q = (px - u)^2 / Vu + (py - v)^2 / Vv``; pairs with ``o * exp(-q / 2) < alpha_min`` are skipped
  (evaluated as ``q > 2 ln(o / alpha_min)``, the same condition without the exp).
  Because of that threshold, only pixels inside ``q <= 2 ln(o / alpha_min)`` can contribute, so the
  enumeration of pairs over that ellipse's bounding box loses nothing.
* Per pixel, Gaussians are composited in increasing camera-frame z:
  ``T_k = prod_{j<k} (1 - alpha_j)``, ``w_k = alpha_k T_k``; early termination: Gaussian k and all
  behind it are dropped once ``T_k (1 - alpha_k) < T_min`` (the 3DGS rule).
  ``T`` is evaluated as ``exp(segmented cumsum(log(1 - alpha)))`` in float64.
* Outputs: colour ``sum w_k c_k``, expected depth ``sum w_k z_k`` (not normalised by alpha), target
  probability ``sum w_k sigmoid(s_k)`` and accumulated alpha ``sum w_k``. No background colour is added.

Memory is bounded by processing image rows (over all views in the batch) in chunks of at most
``RenderConfig.max_pairs_per_chunk`` pairs.

This module is the reference implementation (``RenderConfig(backend="torch")``): the projection is that of
``projection.py``; the default backend is the compiled kernels of ``raster_numba.py`` (same definition; tests
compare the two); ``backend.render`` picks one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .cameras import Cameras
from .config import RenderConfig
from .gaussians import SH_C0, GaussianMap
from .projection import Projection, check_map, project
from .render_output import RenderOutput


@dataclass
class _Items:
    """Visible (view, Gaussian) items in (view, depth) order with their pixel bounding boxes."""

    flat: torch.Tensor  # index into the (V*N) flattened projection
    view: torch.Tensor
    gid: torch.Tensor
    x0: torch.Tensor
    nx: torch.Tensor
    gy0: torch.Tensor  # global rows (view * H + row), inclusive
    gy1: torch.Tensor


def _visible_items(proj: Projection, opacity: torch.Tensor, cams: Cameras, cfg: RenderConfig) -> _Items:
    with torch.no_grad():
        vn, n = proj.z.shape
        w, h = cams.width, cams.height
        o = opacity.detach()[None].expand(vn, n)
        k = 2.0 * torch.log(torch.clamp(o / cfg.alpha_min, min=1.0))  # q bound of pairs with alpha >= alpha_min
        eps = 1e-3  # widen the box by a hair; the exact alpha test filters afterwards
        ru, rv = torch.sqrt(proj.var_u * k), torch.sqrt(proj.var_v * k)
        x0 = torch.ceil(proj.u - ru - 0.5 - eps).clamp(min=0, max=w)
        x1 = torch.floor(proj.u + ru - 0.5 + eps).clamp(min=-1, max=w - 1)
        y0 = torch.ceil(proj.v - rv - 0.5 - eps).clamp(min=0, max=h)
        y1 = torch.floor(proj.v + rv - 0.5 + eps).clamp(min=-1, max=h - 1)
        vis = (proj.z > cfg.near) & (o >= cfg.alpha_min) & (x0 <= x1) & (y0 <= y1)
        vis &= torch.isfinite(proj.u) & torch.isfinite(proj.v)
        zkey = torch.where(vis, proj.z, torch.full_like(proj.z, math.inf))
        order = torch.argsort(zkey, dim=1, stable=True)
        flat = (torch.arange(vn)[:, None] * n + order)[vis.gather(1, order)]
        view = torch.div(flat, n, rounding_mode="floor") if n > 0 else flat
        gid = flat - view * n
        f = lambda t: t.reshape(-1)[flat].long()  # noqa: E731
        x0f, x1f, y0f, y1f = f(x0), f(x1), f(y0), f(y1)
        return _Items(flat, view, gid, x0f, x1f - x0f + 1, view * h + y0f, view * h + y1f)


def _row_chunks(items: _Items, total_rows: int, max_pairs: int) -> list[tuple[int, int]]:
    """Consecutive global-row ranges [r0, r1) holding at most about ``max_pairs`` pairs each."""
    if total_rows == 0:
        return []
    diff = torch.zeros(total_rows + 1, dtype=torch.int64)
    diff.index_add_(0, items.gy0, items.nx)
    diff.index_add_(0, items.gy1 + 1, -items.nx)
    rows = torch.cumsum(diff, 0)[:-1]
    start = torch.cumsum(rows, 0) - rows
    cid = torch.div(start, max(1, max_pairs), rounding_mode="floor")
    _, counts = torch.unique_consecutive(cid, return_counts=True)
    ends = torch.cumsum(counts, 0).tolist()
    return list(zip([0] + ends[:-1], ends))


@dataclass
class Pairs:
    """Contributing (pixel, Gaussian) pairs of one row chunk, sorted by pixel then depth."""

    pix: torch.Tensor  # global pixel index (view * H * W + row * W + col)
    item: torch.Tensor  # index into the chunk's items
    flat: torch.Tensor  # (view * N + gid) per pair
    gid: torch.Tensor  # Gaussian index per pair
    view: torch.Tensor  # view index per pair
    du: torch.Tensor  # px - u
    dv: torch.Tensor  # py - v
    alpha_raw: torch.Tensor  # o * exp(-q/2) before the cap
    alpha: torch.Tensor  # min(alpha_max, alpha_raw)
    T: torch.Tensor  # transmittance in front of the pair
    w: torch.Tensor  # alpha * T
    seg_end: torch.Tensor  # per pair, index of the last pair of its pixel


def _segment_index(pix: torch.Tensor, first: bool) -> torch.Tensor:
    """Per element of a sorted key array, the index of the first (or last) element with the same key."""
    if pix.numel() == 0:
        return pix.new_zeros(0, dtype=torch.int64)
    _, counts = torch.unique_consecutive(pix, return_counts=True)
    ends = torch.cumsum(counts, 0)
    idx = ends - counts if first else ends - 1
    return torch.repeat_interleave(idx, counts)


def _take(t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """t[idx] along dim 0 (index_select is much faster than advanced indexing on CPU)."""
    return t.index_select(0, idx)


def _chunk_pairs(
    items: _Items,
    r0: int,
    r1: int,
    proj_flat: dict[str, torch.Tensor],
    opacity: torch.Tensor,
    cams: Cameras,
    cfg: RenderConfig,
) -> Pairs:
    w, h = cams.width, cams.height
    dtype = proj_flat["u"].dtype
    with torch.no_grad():
        sel = torch.nonzero((items.gy0 < r1) & (items.gy1 >= r0)).squeeze(1)
        gy0 = _take(items.gy0, sel).clamp(min=r0)
        gy1 = _take(items.gy1, sel).clamp(max=r1 - 1)
        nx = _take(items.nx, sel)
        x0 = _take(items.x0, sel)
        view_i = _take(items.view, sel)
        gid_i = _take(items.gid, sel)
        cnt = nx * (gy1 - gy0 + 1)
        m = int(cnt.sum())
        pi = torch.repeat_interleave(torch.arange(len(sel)), cnt)
        start = torch.cumsum(cnt, 0) - cnt
        off = torch.arange(m) - _take(start, pi)
        nxp = _take(nx, pi)
        oy = torch.div(off, nxp, rounding_mode="floor")
        ox = (off - oy * nxp).to(dtype)
        oy = oy.to(dtype)
    flat_i = _take(items.flat, sel)
    # per item: du = px - u = ox - (u - 0.5 - x0), dv = oy - (v - 0.5 - row0)
    cu = _take(proj_flat["u"], flat_i) - 0.5 - x0.to(dtype)
    cv = _take(proj_flat["v"], flat_i) - 0.5 - (gy0 - view_i * h).to(dtype)
    iu = 1.0 / _take(proj_flat["var_u"], flat_i)
    iv = 1.0 / _take(proj_flat["var_v"], flat_i)
    o_i = _take(opacity, gid_i)
    du = ox - _take(cu, pi)
    dv = oy - _take(cv, pi)
    q = du * du * _take(iu, pi) + dv * dv * _take(iv, pi)
    with torch.no_grad():
        # skip rule: alpha_raw = o exp(-q/2) < alpha_min  <=>  q > 2 ln(o / alpha_min)
        kq = 2.0 * torch.log(o_i.detach() / cfg.alpha_min)
        keep = torch.nonzero(q <= _take(kq, pi)).squeeze(1)
        pik = _take(pi, keep)
        local = (_take(gy0, pik) - r0) * w + _take(x0, pik) + _take(ox, keep).long()
        local = local + _take(oy, keep).long() * w
        key = local.to(torch.int32) if (r1 - r0) * w < 2**31 else local
        perm = torch.argsort(key, stable=True)
        order = _take(keep, perm)
        pi_s = _take(pik, perm)
        pix = _take(local, perm) + r0 * w
        seg_first = _segment_index(pix, first=True)
    du, dv = _take(du, order), _take(dv, order)
    a_raw = _take(o_i, pi_s) * torch.exp(-0.5 * _take(q, order))
    alpha = torch.clamp(a_raw, max=cfg.alpha_max)
    lg = torch.log1p(-alpha).double()
    excl = torch.cumsum(lg, 0) - lg
    log_t = excl - _take(excl, seg_first)
    with torch.no_grad():
        contrib = torch.nonzero((log_t + lg).exp() >= cfg.transmittance_min).squeeze(1)
    T = torch.exp(_take(log_t, contrib)).to(dtype)
    alpha, a_raw = _take(alpha, contrib), _take(a_raw, contrib)
    du, dv = _take(du, contrib), _take(dv, contrib)
    with torch.no_grad():
        pix = _take(pix, contrib)
        pi_c = _take(pi_s, contrib)
        seg_end = _segment_index(pix, first=False)
    return Pairs(pix, pi_c, _take(flat_i, pi_c), _take(gid_i, pi_c), _take(view_i, pi_c), du, dv, a_raw, alpha, T,
                 alpha * T, seg_end)


def iter_pairs(gmap: GaussianMap, cams: Cameras, cfg: RenderConfig):
    """Yield (projection, flat projection dict, Pairs) per row chunk of the batch (internal building block)."""
    check_map(gmap)
    proj = project(gmap.means, gmap.log_scales, cams, cfg)
    opacity = gmap.opacities
    items = _visible_items(proj, opacity, cams, cfg)
    flat = {k: getattr(proj, k).reshape(-1) for k in ("x", "y", "z", "u", "v", "var_u", "var_v")}
    for r0, r1 in _row_chunks(items, len(cams) * cams.height, cfg.max_pairs_per_chunk):
        yield proj, flat, _chunk_pairs(items, r0, r1, flat, opacity, cams, cfg)


def render_reference(gmap: GaussianMap, cams: Cameras, cfg: RenderConfig = RenderConfig()) -> RenderOutput:
    """The pure-PyTorch reference renderer (whatever ``cfg.backend`` says)."""
    dtype = gmap.dtype
    vn, h, w = len(cams), cams.height, cams.width
    p = vn * h * w
    acc = torch.zeros(p, dtype=dtype)
    dep = torch.zeros(p, dtype=dtype)
    sem = torch.zeros(p, dtype=dtype)
    rgb = torch.zeros(p, 3, dtype=dtype)
    med = torch.full((p,), math.inf, dtype=dtype)
    colors = SH_C0 * gmap.sh0 + 0.5
    sprob = torch.sigmoid(gmap.semantic_logits)
    for _, flat, pr in iter_pairs(gmap, cams, cfg):
        acc = acc.index_add(0, pr.pix, pr.w)
        dep = dep.index_add(0, pr.pix, pr.w * _take(flat["z"], pr.flat))
        sem = sem.index_add(0, pr.pix, pr.w * _take(sprob, pr.gid))
        rgb = rgb.index_add(0, pr.pix, pr.w[:, None] * _take(colors, pr.gid))
        with torch.no_grad():
            cross = torch.nonzero((pr.T >= 0.5) & (pr.T * (1.0 - pr.alpha) < 0.5)).squeeze(1)
            med[_take(pr.pix, cross)] = _take(_take(flat["z"], pr.flat), cross).detach()
    return RenderOutput(
        rgb.reshape(vn, h, w, 3), dep.reshape(vn, h, w), sem.reshape(vn, h, w), acc.reshape(vn, h, w), med.reshape(vn, h, w)
    )
