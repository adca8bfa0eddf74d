"""Compiled CPU kernels (numba) of the rasteriser: forward pass, backward pass and the exact Fisher diagonal.

The kernels implement exactly the definition of ``render_torch.py`` (which stays the reference the tests
compare against): the same projection (computed by ``projection.project`` in torch, so autograd handles
the chain rule from screen space to the map parameters), the same visible items, bounding boxes and
depth order (``render_torch._visible_items``), the 1/255 skip (``q > 2 ln(o / alpha_min)``), the 0.99 cap,
the 3DGS early-termination rule (a Gaussian whose inclusion would drop T below ``transmittance_min``
is not composited, nor is anything behind it) and the depth convention (un-normalised expected
camera-frame z). Only the arithmetic differs: transmittance is a running float64 product instead of
``exp(cumsum(log1p(-alpha)))``, suffix sums are accumulated back to front instead of as differences
of prefix sums.

Why one file of ~800 lines: the three kernels share the item tables, their packing and the band/thread
plumbing, and numba compiles (and caches) them per module; split, each part would re-import the others'
jitted helpers and the reference-equivalence argument above would be spread over several files.

Design
------
* Everything inside the kernels is **float64** (inputs are converted; outputs are cast back to the
  map's dtype). The loops are scalar (one pair at a time), where float64 costs the same as float32 on
  x86, and it makes a float64 map agree with the float64 reference to ~1e-12 (tested), so a float32
  comparison only measures the reference's own float32 rounding. One signature per kernel also means
  one compilation.
* ``_k_items`` (threaded over views) finds the visible items exactly as the reference does, sorts each
  view's items by z (a stable radix sort, so ties keep the Gaussian order as ``torch.argsort(stable=True)``)
  and packs their data. It also tabulates the separable factors of alpha: per box column
  ``qu = du^2 / Vu`` and ``exp(-qu / 2)``, per box row ``qv`` and ``exp(-qv / 2)`` and the row's column
  range that can pass the skip test (the ellipse's chord, widened by 1e-3 px); so per pair only
  ``q = qu + qv`` (the reference's expression), the exact skip test ``q > 2 ln(o / alpha_min)`` and one
  product ``alpha = (o e^{-qv/2}) e^{-qu/2}`` remain. The exponentials along a side come from the exact
  recurrence ``e_{k+1} = e_k exp(-(d_k + 1/2) / V)`` (relative rounding < 1e-13).
* Compositing is in *splat order*: a work unit walks its view's items front to back and updates a
  per-pixel state (transmittance, running sums); a pixel whose transmittance would drop below
  ``transmittance_min`` is marked terminated (T = 0) and skipped from then on. This is exactly the
  per-pixel front-to-back loop of the reference, without building per-pixel lists.
* Work is split into units ``(view, band)``: a band is every ``nb``-th image row of one view
  (interleaved, so an object in the image centre is spread over all units); ``nb`` = 4 for one view (the
  training step), 1 for >= 4 views (candidates). ``nb`` depends only on the number of views and the
  image height, never on the thread count, so results are bitwise independent of it (tested).
* Backward and Fisher accumulate per-item sums in registers while walking one item, then add them to
  ``acc[band, item]``: a unit owns its slice, so there are no races and no atomics; the bands are summed
  in a fixed order afterwards.
* Backward: the forward's outputs are the totals, so the suffix sums come for free:
  ``d loss / d alpha_k = S_k T_k - (G . out - sum_{j<=k} S_j w_j) / (1 - alpha_k)`` with ``S_k = G . f_k``.
  It returns gradients with respect to the screen-space quantities (u, v, Vu, Vv, z per (view,
  Gaussian); opacity, colour, target probability per Gaussian); ``_Rasterize`` is a
  ``torch.autograd.Function``, and torch autograd chains them through ``projection.project``, so the
  trainer's ``loss.backward()`` works unchanged.
* Fisher: pass 1 composites the per-pixel totals ``C_b`` (5 channels), pass 2 recomposites and uses
  ``R_k = C_b - sum_{j<=k} f_j w_j``. The world-frame diagonal of the means is accumulated as a
  camera-frame 3x3 matrix per item and rotated once per item: ``diag(R M R^T)``.
* Threads: numba's ``workqueue`` layer (set unless ``$NUMBA_THREADING_LAYER`` says otherwise; see
  below), ``RenderConfig.kernel_threads`` threads (0: all cores).
* Compilation: every kernel is ``@njit(parallel=True, cache=True, fastmath=False)`` (the per-view
  helpers are plain ``@njit(cache=True)``); the machine code is cached on disk (``__pycache__`` next to
  this file, or ``$NUMBA_CACHE_DIR``), so only the first process on a machine compiles.
  ``warm_up()`` loads (or compiles) every kernel by running it on a tiny scene; ``GaussianMapper``
  calls it once per process at construction, so neither compilation nor cache loading lands in a
  decision.
"""
from __future__ import annotations

import math
import time

import os

import numba
import numpy as np
import torch
from numba import njit, prange

if "NUMBA_THREADING_LAYER" not in os.environ:
    # numba's own thread pool. With the OpenMP layer, launching a parallel region can cost far more than a
    # small kernel's work while other processes keep the cores busy (figures: docs/gaussian_map.md).
    # workqueue must not be entered from two Python threads at once.
    numba.config.THREADING_LAYER = "workqueue"

from .cameras import Cameras
from .config import RenderConfig
from .gaussians import SH_C0, GaussianMap
from .projection import check_map, project
from .render_output import RenderOutput

_JIT = dict(parallel=True, cache=True, fastmath=False, nogil=True)
_BANDS_TARGET = 4
"""Units per call are about max(V, 4): one view is split into 4 interleaved row bands."""


def num_bands(num_views: int, height: int) -> int:
    """Row bands per view: ~4 units in all for a few views, 1 band per view for many (independent of threads)."""
    return int(max(1, min(height, math.ceil(_BANDS_TARGET / max(1, num_views)))))


# ----------------------------------------------------------------------------------------------- kernels
# per-item data columns (items in view-major depth order; every array below is float64)
_U, _V, _IU, _IV, _Z, _KQ, _O, _C0, _C1, _C2, _SP, _VU, _VV = range(13)
_NDATA = 13


@njit(cache=True, fastmath=False, nogil=True)
def _argsort_positive(x):
    """Stable argsort of non-negative finite float64 values (LSD radix sort on their bit patterns, 8-bit digits).

    For non-negative IEEE doubles the bit pattern read as an unsigned integer is monotonic in the value, so
    the order is exactly that of a stable comparison sort (and it is faster than numba's own sort).
    """
    n = len(x)
    keys = x.view(np.uint64)
    idx = np.arange(n)
    tmp = np.empty(n, np.int64)
    cnt = np.empty(257, np.int64)
    for shift in range(0, 64, 8):
        cnt[:] = 0
        for i in range(n):
            cnt[((keys[idx[i]] >> np.uint64(shift)) & np.uint64(255)) + 1] += 1
        if cnt.max() == n:  # every key has the same digit: this pass would not move anything
            continue
        for b in range(256):
            cnt[b + 1] += cnt[b]
        for i in range(n):
            d = (keys[idx[i]] >> np.uint64(shift)) & np.uint64(255)
            tmp[cnt[d]] = idx[i]
            cnt[d] += 1
        idx, tmp = tmp, idx
    return idx


_SER = dict(cache=True, fastmath=False, nogil=True)


@njit(**_SER)
def _kbox(opac, amin):
    """Per Gaussian, the q bound of its pixel box: 2 ln(max(o / alpha_min, 1)) (as ``render_torch._visible_items``)."""
    k = np.zeros(len(opac))
    for g in range(len(opac)):
        r = opac[g] / amin
        if r > 1.0:
            k[g] = 2.0 * np.log(r)
    return k


@njit(**_SER)
def _items_count(view, n, H, W, u, v, vu, vv, z, opac, kbox, near, amin, eps, vis, box):
    """Phase 1 of ``_k_items`` for one view: visibility and boxes; returns (items, box columns, box rows)."""
    c = 0
    nc = 0
    nr = 0
    for g in range(n):
        f = view * n + g
        o = opac[g]
        if not (z[f] > near and o >= amin and np.isfinite(u[f]) and np.isfinite(v[f])):
            continue
        kk = kbox[g]
        ru = np.sqrt(vu[f] * kk)
        rv = np.sqrt(vv[f] * kk)
        a0 = min(max(np.ceil(u[f] - ru - 0.5 - eps), 0.0), float(W))
        a1 = min(max(np.floor(u[f] + ru - 0.5 + eps), -1.0), float(W - 1))
        b0 = min(max(np.ceil(v[f] - rv - 0.5 - eps), 0.0), float(H))
        b1 = min(max(np.floor(v[f] + rv - 0.5 + eps), -1.0), float(H - 1))
        if a0 <= a1 and b0 <= b1:
            vis[f] = True
            box[f, 0] = int(a0)
            box[f, 1] = int(a1)
            box[f, 2] = int(b0)
            box[f, 3] = int(b1)
            c += 1
            nc += int(a1 - a0) + 1
            nr += int(b1 - b0) + 1
    return c, nc, nr


@njit(**_SER)
def _items_fill(view, n, c, i0, c0, r0, u, v, vu, vv, z, opac, feat, amin, vis, box,
                flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx):
    """Phase 2 of ``_k_items`` for one view: depth order, packed per-item data, and the separable factors of
    alpha = o e^{-qv/2} e^{-qu/2} per box column (qu = du^2 / Vu) and box row (qv = dv^2 / Vv), with each row's
    column range that can pass q <= kq (the ellipse's chord widened by 1e-3 px; the exact test is still made)."""
    idx = np.empty(c, np.int64)
    zz = np.empty(c)
    j = 0
    for g in range(n):
        if vis[view * n + g]:
            idx[j] = g
            zz[j] = z[view * n + g]
            j += 1
    order = _argsort_positive(zz)  # stable: ties keep the Gaussian order, as the reference
    cpos = c0
    rpos = r0
    for j in range(c):
        g = idx[order[j]]
        f = view * n + g
        it = i0 + j
        flat[it] = f
        for t in range(4):
            ibox[it, t] = box[f, t]
        o = opac[g]
        iu = 1.0 / vu[f]
        iv = 1.0 / vv[f]
        kq = 2.0 * np.log(o / amin)
        data[it, _U] = u[f]
        data[it, _V] = v[f]
        data[it, _IU] = iu
        data[it, _IV] = iv
        data[it, _Z] = z[f]
        data[it, _KQ] = kq
        data[it, _O] = o
        data[it, _C0] = feat[g, 0]
        data[it, _C1] = feat[g, 1]
        data[it, _C2] = feat[g, 2]
        data[it, _SP] = feat[g, 3]
        data[it, _VU] = vu[f]
        data[it, _VV] = vv[f]
        x0, x1, y0, y1 = box[f, 0], box[f, 1], box[f, 2], box[f, 3]
        uf = u[f]
        # exp(-qu/2) along the columns by the exact recurrence e_{k+1} = e_k exp(-(du_k + 1/2) / Vu) (3 exps per
        # box side instead of one per column; relative rounding < 1e-13 for any box width used here)
        cstart[it] = cpos
        du = x0 + 0.5 - uf
        e = np.exp(-0.5 * du * du * iu)
        ratio = np.exp(-(du + 0.5) * iu)
        step = np.exp(-iu)
        for x in range(x0, x1 + 1):
            du = x + 0.5 - uf
            cq[cpos] = du * du * iu
            ce[cpos] = e
            e *= ratio
            ratio *= step
            cpos += 1
        rstart[it] = rpos
        dv = y0 + 0.5 - v[f]
        e = np.exp(-0.5 * dv * dv * iv)
        ratio = np.exp(-(dv + 0.5) * iv)
        step = np.exp(-iv)
        for y in range(y0, y1 + 1):
            dv = y + 0.5 - v[f]
            qv = dv * dv * iv
            rq[rpos] = qv
            re[rpos] = e
            e *= ratio
            ratio *= step
            if qv > kq:  # q >= qv for every pixel of the row
                rx[rpos, 0] = 1
                rx[rpos, 1] = 0
            else:
                ext = np.sqrt((kq - qv) / iu)
                rx[rpos, 0] = int(max(float(x0), np.ceil(uf - 0.5 - ext - 1e-3)))
                rx[rpos, 1] = int(min(float(x1), np.floor(uf - 0.5 + ext + 1e-3)))
            rpos += 1


@njit(**_SER)
def _alloc_items(nv, count, ccount, rcount):
    view_start = np.zeros(nv + 1, np.int64)
    cview = np.zeros(nv + 1, np.int64)
    rview = np.zeros(nv + 1, np.int64)
    for view in range(nv):
        view_start[view + 1] = view_start[view] + count[view]
        cview[view + 1] = cview[view] + ccount[view]
        rview[view + 1] = rview[view] + rcount[view]
    m = view_start[nv]
    return (view_start, cview, rview, np.empty(m, np.int64), np.empty((m, 4), np.int64), np.empty((m, _NDATA)),
            np.empty(m, np.int64), np.empty(cview[nv]), np.empty(cview[nv]), np.empty(m, np.int64), np.empty(rview[nv]),
            np.empty(rview[nv]), np.empty((rview[nv], 2), np.int64))


@njit(**_JIT)
def _k_items(nv, n, H, W, u, v, vu, vv, z, opac, feat, near, amin, eps):
    """Visible (view, Gaussian) items sorted per view by camera z (stable), with their pixel boxes and data.

    Exactly ``render_torch._visible_items``: visible iff z > near, o >= alpha_min, finite (u, v) and a non-empty
    box; the box is that of the ellipse q <= 2 ln(max(o / alpha_min, 1)), widened by ``eps`` px and clipped.
    """
    kbox = _kbox(opac, amin)
    vis = np.zeros(nv * n, np.bool_)
    box = np.empty((nv * n, 4), np.int64)
    count = np.zeros(nv, np.int64)
    ccount = np.zeros(nv, np.int64)
    rcount = np.zeros(nv, np.int64)
    for view in prange(nv):
        count[view], ccount[view], rcount[view] = _items_count(view, n, H, W, u, v, vu, vv, z, opac, kbox, near, amin,
                                                               eps, vis, box)
    out = _alloc_items(nv, count, ccount, rcount)
    view_start, cview, rview, flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx = out
    for view in prange(nv):
        _items_fill(view, n, count[view], view_start[view], cview[view], rview[view], u, v, vu, vv, z, opac, feat, amin,
                    vis, box, flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx)
    return view_start, flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx


@njit(**_SER)
def _k_items_serial(nv, n, H, W, u, v, vu, vv, z, opac, feat, near, amin, eps):
    """``_k_items`` without threads (for a few views, where launching the thread pool costs more than the work)."""
    kbox = _kbox(opac, amin)
    vis = np.zeros(nv * n, np.bool_)
    box = np.empty((nv * n, 4), np.int64)
    count = np.zeros(nv, np.int64)
    ccount = np.zeros(nv, np.int64)
    rcount = np.zeros(nv, np.int64)
    for view in range(nv):
        count[view], ccount[view], rcount[view] = _items_count(view, n, H, W, u, v, vu, vv, z, opac, kbox, near, amin,
                                                               eps, vis, box)
    out = _alloc_items(nv, count, ccount, rcount)
    view_start, cview, rview, flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx = out
    for view in range(nv):
        _items_fill(view, n, count[view], view_start[view], cview[view], rview[view], u, v, vu, vv, z, opac, feat, amin,
                    vis, box, flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx)
    return view_start, flat, ibox, data, cstart, cq, ce, rstart, rq, re, rx


@njit(**_JIT)
def _k_forward(nv, H, W, nb, view_start, box, data, cstart, cq, ce, rstart, rq, re, rx, amax, tmin, out, med):
    """out[pix] = (r, g, b, depth, target prob, alpha); med[pix] = median depth (inf if T never crosses 0.5)."""
    for ui in prange(nv * nb):
        view = ui // nb
        band = ui - view * nb
        nrows = (H - band + nb - 1) // nb
        T = np.ones(nrows * W)
        C = np.zeros((nrows * W, 6))
        M = np.full(nrows * W, np.inf)
        for it in range(view_start[view], view_start[view + 1]):
            x0, y0, y1 = box[it, 0], box[it, 2], box[it, 3]
            r = y0 + ((band - y0) % nb)
            if r > y1:
                continue
            kq, o = data[it, _KQ], data[it, _O]
            f0, f1, f2, f3, f4 = data[it, _C0], data[it, _C1], data[it, _C2], data[it, _Z], data[it, _SP]
            cs = cstart[it] - x0
            rs = rstart[it] - y0
            while r <= y1:
                xa, xb = rx[rs + r, 0], rx[rs + r, 1]
                qv = rq[rs + r]
                ov = o * re[rs + r]
                base = (r // nb) * W
                r += nb
                for x in range(xa, xb + 1):
                    p = base + x
                    tp = T[p]
                    if tp == 0.0:  # terminated
                        continue
                    if cq[cs + x] + qv > kq:
                        continue
                    a = ov * ce[cs + x]
                    if a > amax:
                        a = amax
                    tn = tp * (1.0 - a)
                    if tn < tmin:
                        T[p] = 0.0
                        continue
                    w = a * tp
                    C[p, 0] += w * f0
                    C[p, 1] += w * f1
                    C[p, 2] += w * f2
                    C[p, 3] += w * f3
                    C[p, 4] += w * f4
                    C[p, 5] += w
                    if tp >= 0.5 and tn < 0.5:
                        M[p] = f3
                    T[p] = tn
        for lr in range(nrows):
            pix0 = (view * H + band + lr * nb) * W
            for col in range(W):
                p = lr * W + col
                for c in range(6):
                    out[pix0 + col, c] = C[p, c]
                med[pix0 + col] = M[p]


@njit(**_JIT)
def _k_backward(nv, H, W, nb, view_start, box, data, cstart, cq, ce, rstart, rq, re, rx, amax, tmin, out, grad, acc):
    """acc[band, item] += d loss / d (u, v, Vu, Vv, z, opacity, r, g, b, target prob), given the forward's
    outputs ``out`` and the loss gradient ``grad`` of the 6 outputs per pixel.

    Per pair, with S_k = G . f_k (G: the pixel's output gradient, f_k = (r, g, b, z, p, 1)):
    d loss / d alpha_k = S_k T_k - (G . out - sum_{j<=k} S_j w_j) / (1 - alpha_k).
    """
    for ui in prange(nv * nb):
        view = ui // nb
        band = ui - view * nb
        nrows = (H - band + nb - 1) // nb
        T = np.ones(nrows * W)
        G = np.empty((nrows * W, 6))
        rest = np.empty(nrows * W)  # G . out - sum over the composited pairs so far of S_j w_j
        for lr in range(nrows):
            pix0 = (view * H + band + lr * nb) * W
            for col in range(W):
                p = lr * W + col
                gc = 0.0
                for c in range(6):
                    G[p, c] = grad[pix0 + col, c]
                    gc += G[p, c] * out[pix0 + col, c]
                rest[p] = gc
        for it in range(view_start[view], view_start[view + 1]):
            x0, y0, y1 = box[it, 0], box[it, 2], box[it, 3]
            r = y0 + ((band - y0) % nb)
            if r > y1:
                continue
            u, v, iu, iv, kq, o = data[it, _U], data[it, _V], data[it, _IU], data[it, _IV], data[it, _KQ], data[it, _O]
            f0, f1, f2, f3, f4 = data[it, _C0], data[it, _C1], data[it, _C2], data[it, _Z], data[it, _SP]
            cs = cstart[it] - x0
            rs = rstart[it] - y0
            a_u = 0.0
            a_v = 0.0
            a_vu = 0.0
            a_vv = 0.0
            a_z = 0.0
            a_o = 0.0
            a_0 = 0.0
            a_1 = 0.0
            a_2 = 0.0
            a_4 = 0.0
            while r <= y1:
                xa, xb = rx[rs + r, 0], rx[rs + r, 1]
                qv = rq[rs + r]
                ev = re[rs + r]
                ov = o * ev
                dv = r + 0.5 - v
                base = (r // nb) * W
                r += nb
                for x in range(xa, xb + 1):
                    p = base + x
                    tp = T[p]
                    if tp == 0.0:
                        continue
                    if cq[cs + x] + qv > kq:
                        continue
                    a = ov * ce[cs + x]  # the forward's alpha, bit for bit
                    capped = a > amax
                    if capped:
                        a = amax
                    tn = tp * (1.0 - a)
                    if tn < tmin:
                        T[p] = 0.0
                        continue
                    T[p] = tn
                    w = a * tp
                    g0, g1, g2, g3, g4, g5 = G[p, 0], G[p, 1], G[p, 2], G[p, 3], G[p, 4], G[p, 5]
                    sk = g0 * f0 + g1 * f1 + g2 * f2 + g3 * f3 + g4 * f4 + g5
                    rest[p] -= sk * w
                    a_z += g3 * w
                    a_0 += g0 * w
                    a_1 += g1 * w
                    a_2 += g2 * w
                    a_4 += g4 * w
                    if not capped:
                        dlda = sk * tp - rest[p] / (1.0 - a)
                        a_o += dlda * ev * ce[cs + x]  # d alpha / d o = exp(-q / 2)
                        t = dlda * a
                        du = x + 0.5 - u
                        a_u += t * du * iu
                        a_v += t * dv * iv
                        a_vu += 0.5 * t * du * du * iu * iu
                        a_vv += 0.5 * t * dv * dv * iv * iv
            acc[band, it, 0] += a_u
            acc[band, it, 1] += a_v
            acc[band, it, 2] += a_vu
            acc[band, it, 3] += a_vv
            acc[band, it, 4] += a_z
            acc[band, it, 5] += a_o
            acc[band, it, 6] += a_0
            acc[band, it, 7] += a_1
            acc[band, it, 8] += a_2
            acc[band, it, 9] += a_4


@njit(cache=True, fastmath=False, nogil=True)
def _quad(x, y, z, m00, m01, m02, m11, m12, m22):
    """r^T M r for the symmetric M (a world-frame diagonal entry of R M R^T; clipped at 0 against rounding)."""
    val = x * x * m00 + y * y * m11 + z * z * m22 + 2.0 * (x * y * m01 + x * z * m02 + y * z * m12)
    return val if val > 0.0 else 0.0


@njit(**_JIT)
def _k_fisher(nv, H, W, nb, view_start, box, data, cstart, cq, ce, rstart, rq, re, rx, amax, tmin,
              rot, fx, fy, cx, cy, lam, dil, c0, acc):
    """acc[band, item] += per-pair squared Jacobians: means (3, world), log scale, opacity logit, sh0 (one value for
    each of the 3 channels), semantic logit, and the rendered weight sum_p w (the item's visibility mass, pixels).

    Two passes over the view's items in depth order: the first composites the totals C_b per pixel, the
    second recomposites and uses R_k = C - sum_{j<=k} f_j w_j:  d out / d alpha_k = f_k T_k - R_k / (1 - alpha_k).
    """
    for ui in prange(nv * nb):
        view = ui // nb
        band = ui - view * nb
        nrows = (H - band + nb - 1) // nb
        T = np.ones(nrows * W)
        C = np.zeros((nrows * W, 5))
        i0, i1 = view_start[view], view_start[view + 1]
        for it in range(i0, i1):  # pass 1: totals
            x0, y0, y1 = box[it, 0], box[it, 2], box[it, 3]
            r = y0 + ((band - y0) % nb)
            if r > y1:
                continue
            kq, o = data[it, _KQ], data[it, _O]
            f0, f1, f2, f3, f4 = data[it, _C0], data[it, _C1], data[it, _C2], data[it, _Z], data[it, _SP]
            cs = cstart[it] - x0
            rs = rstart[it] - y0
            while r <= y1:
                xa, xb = rx[rs + r, 0], rx[rs + r, 1]
                qv = rq[rs + r]
                ov = o * re[rs + r]
                base = (r // nb) * W
                r += nb
                for x in range(xa, xb + 1):
                    p = base + x
                    tp = T[p]
                    if tp == 0.0:
                        continue
                    if cq[cs + x] + qv > kq:
                        continue
                    a = ov * ce[cs + x]
                    if a > amax:
                        a = amax
                    tn = tp * (1.0 - a)
                    if tn < tmin:
                        T[p] = 0.0
                        continue
                    w = a * tp
                    C[p, 0] += w * f0
                    C[p, 1] += w * f1
                    C[p, 2] += w * f2
                    C[p, 3] += w * f3
                    C[p, 4] += w * f4
                    T[p] = tn
        T[:] = 1.0
        r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
        r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
        r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
        fxv, fyv, cxv, cyv = fx[view], fy[view], cx[view], cy[view]
        l0, l1, l2, l3, l4 = lam[0], lam[1], lam[2], lam[3], lam[4]
        for it in range(i0, i1):  # pass 2: Jacobians
            x0, y0, y1 = box[it, 0], box[it, 2], box[it, 3]
            r = y0 + ((band - y0) % nb)
            if r > y1:
                continue
            u, v, iu, iv, kq, o = data[it, _U], data[it, _V], data[it, _IU], data[it, _IV], data[it, _KQ], data[it, _O]
            f0, f1, f2, f3, f4 = data[it, _C0], data[it, _C1], data[it, _C2], data[it, _Z], data[it, _SP]
            vud = data[it, _VU] - dil
            vvd = data[it, _VV] - dil
            zi = 1.0 / f3
            fxz = fxv * zi
            fyz = fyv * zi
            uc = u - cxv
            vc = v - cyv
            cs = cstart[it] - x0
            rs = rstart[it] - y0
            # camera-frame sums: M = sum s_all a a^T (a = d alpha / d p_cam), D = sum d3 w a, sw2 = sum w^2;
            # the world-frame diagonal is diag(R (M + l3 (e_z D^T + D e_z^T + sw2 e_z e_z^T)) R^T) (see the docs)
            M00 = 0.0
            M01 = 0.0
            M02 = 0.0
            M11 = 0.0
            M12 = 0.0
            M22 = 0.0
            D0 = 0.0
            D1 = 0.0
            D2 = 0.0
            sw2 = 0.0
            e_l = 0.0
            e_o = 0.0
            e_w = 0.0
            while r <= y1:
                xa, xb = rx[rs + r, 0], rx[rs + r, 1]
                qv = rq[rs + r]
                ov = o * re[rs + r]
                dv = r + 0.5 - v
                gvr = dv * iv
                hv = dv * dv * iv * iv * vvd
                base = (r // nb) * W
                r += nb
                for x in range(xa, xb + 1):
                    p = base + x
                    tp = T[p]
                    if tp == 0.0:
                        continue
                    if cq[cs + x] + qv > kq:
                        continue
                    ar = ov * ce[cs + x]
                    a = ar if ar <= amax else amax
                    tn = tp * (1.0 - a)
                    if tn < tmin:
                        T[p] = 0.0
                        continue
                    T[p] = tn
                    w = a * tp
                    R0 = C[p, 0] - f0 * w  # sum over the later composited pairs of the pixel
                    R1 = C[p, 1] - f1 * w
                    R2 = C[p, 2] - f2 * w
                    R3 = C[p, 3] - f3 * w
                    R4 = C[p, 4] - f4 * w
                    C[p, 0] = R0
                    C[p, 1] = R1
                    C[p, 2] = R2
                    C[p, 3] = R3
                    C[p, 4] = R4
                    e_w += w
                    sw2 += w * w
                    if ar > amax:  # the cap is active: d alpha / d theta = 0; only the direct depth term remains
                        continue
                    inv = 1.0 / (1.0 - a)
                    d0 = f0 * tp - R0 * inv
                    d1 = f1 * tp - R1 * inv
                    d2 = f2 * tp - R2 * inv
                    d3 = f3 * tp - R3 * inv
                    d4 = f4 * tp - R4 * inv
                    s_all = l0 * d0 * d0 + l1 * d1 * d1 + l2 * d2 * d2 + l3 * d3 * d3 + l4 * d4 * d4
                    du = x + 0.5 - u
                    gu = ar * du * iu  # d alpha / d u
                    gv = ar * gvr  # d alpha / d v
                    hs = 0.5 * ar * (du * du * iu * iu * vud + hv)  # sum_V d alpha / d V (V - d)
                    a0 = gu * fxz
                    a1 = gv * fyz
                    a2 = -(gu * uc + gv * vc + 2.0 * hs) * zi
                    sa0 = s_all * a0
                    sa1 = s_all * a1
                    sa2 = s_all * a2
                    M00 += sa0 * a0
                    M01 += sa0 * a1
                    M02 += sa0 * a2
                    M11 += sa1 * a1
                    M12 += sa1 * a2
                    M22 += sa2 * a2
                    dw = d3 * w
                    D0 += dw * a0
                    D1 += dw * a1
                    D2 += dw * a2
                    e_l += s_all * hs * hs
                    e_o += s_all * ar * ar
            M02 += l3 * D0
            M12 += l3 * D1
            M22 += l3 * (2.0 * D2 + sw2)
            acc[band, it, 0] += _quad(r00, r01, r02, M00, M01, M02, M11, M12, M22)
            acc[band, it, 1] += _quad(r10, r11, r12, M00, M01, M02, M11, M12, M22)
            acc[band, it, 2] += _quad(r20, r21, r22, M00, M01, M02, M11, M12, M22)
            acc[band, it, 3] += 4.0 * e_l
            acc[band, it, 4] += e_o * (1.0 - o) * (1.0 - o)
            acc[band, it, 5] += l0 * c0 * c0 * sw2
            sp = f4 * (1.0 - f4)
            acc[band, it, 6] += l4 * sp * sp * sw2
            acc[band, it, 7] += e_w


# ----------------------------------------------------------------------------------------------- glue
class Raster:
    """Visible items of a batch (exactly as ``render_torch._visible_items``) in the kernels' layout."""

    def __init__(self, proj, opacity: torch.Tensor, feat: np.ndarray, cams: Cameras, cfg: RenderConfig):
        vn, n = proj.z.shape
        self.nv, self.n, self.h, self.w = vn, n, cams.height, cams.width
        self.nb = num_bands(vn, self.h)
        self.threads = int(cfg.kernel_threads)
        d = lambda t: np.ascontiguousarray(t.detach().reshape(-1).numpy(), dtype=np.float64)  # noqa: E731
        items = _k_items if vn >= 8 else _k_items_serial
        with _threads(self.threads):
            (self.view_start, self.flat, self.box, self.data, self.cstart, self.cq, self.ce, self.rstart, self.rq,
             self.re, self.rx) = items(
                vn, n, self.h, self.w, d(proj.u), d(proj.v), d(proj.var_u), d(proj.var_v), d(proj.z), d(opacity),
                feat, float(cfg.near), float(cfg.alpha_min), 1e-3,
            )
        self.gid = self.flat % max(n, 1)
        self.amax, self.tmin = float(cfg.alpha_max), float(cfg.transmittance_min)

    def common(self) -> tuple:
        return (self.nv, self.h, self.w, self.nb, self.view_start, self.box, self.data, self.cstart, self.cq, self.ce,
                self.rstart, self.rq, self.re, self.rx, self.amax, self.tmin)


class _threads:
    """Run a kernel with ``n`` numba threads (0: all cores)."""

    def __init__(self, n: int):
        self.n = n

    def __enter__(self):
        self.prev = numba.get_num_threads()
        if self.n > 0:
            numba.set_num_threads(min(self.n, numba.config.NUMBA_NUM_THREADS))
        return self

    def __exit__(self, *exc):
        numba.set_num_threads(self.prev)


def _feat(colors: torch.Tensor, sprob: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(torch.cat([colors.detach(), sprob.detach()[:, None]], 1).numpy(), dtype=np.float64)


class _Rasterize(torch.autograd.Function):
    """(u, v, Vu, Vv, z per (view, Gaussian); opacity, colour, target probability per Gaussian) -> images."""

    @staticmethod
    def forward(ctx, u, v, var_u, var_v, z, opacity, colors, sprob, raster: Raster):  # noqa: D102
        p = raster.nv * raster.h * raster.w
        out = np.zeros((p, 6))
        med = np.full(p, np.inf)
        with _threads(raster.threads):
            _k_forward(*raster.common(), out, med)
        ctx.raster, ctx.out = raster, out
        ctx.dtype = u.dtype
        ctx.n_flat, ctx.n = u.shape[0], opacity.shape[0]
        t = torch.from_numpy(out).to(u.dtype)
        m = torch.from_numpy(med).to(u.dtype)
        ctx.mark_non_differentiable(m)
        return t[:, :3].contiguous(), t[:, 3].contiguous(), t[:, 4].contiguous(), t[:, 5].contiguous(), m

    @staticmethod
    def backward(ctx, g_rgb, g_depth, g_sem, g_alpha, _g_med):  # noqa: D102
        r: Raster = ctx.raster
        p = r.nv * r.h * r.w
        grad = np.zeros((p, 6))
        for i, gt in ((slice(0, 3), g_rgb), (3, g_depth), (4, g_sem), (5, g_alpha)):
            if gt is not None:
                grad[:, i] = gt.detach().double().numpy()
        acc = np.zeros((r.nb, len(r.flat), 10))
        with _threads(r.threads):
            _k_backward(*r.common(), ctx.out, grad, acc)
        s = acc.sum(0)
        dt = ctx.dtype
        flat = torch.from_numpy(r.flat)
        gid = torch.from_numpy(r.gid)
        per_flat = []
        for c in range(5):
            t = torch.zeros(ctx.n_flat, dtype=torch.float64)
            t[flat] = torch.from_numpy(np.ascontiguousarray(s[:, c]))
            per_flat.append(t.to(dt))
        g_gauss = torch.zeros(ctx.n, 5, dtype=torch.float64).index_add_(0, gid, torch.from_numpy(s[:, 5:]))
        g_gauss = g_gauss.to(dt)
        return (*per_flat, g_gauss[:, 0].contiguous(), g_gauss[:, 1:4].contiguous(), g_gauss[:, 4].contiguous(), None)


def render_numba(gmap: GaussianMap, cams: Cameras, cfg: RenderConfig) -> RenderOutput:
    """``backend.render`` computed by the compiled kernels (differentiable through ``_Rasterize``)."""
    check_map(gmap)
    vn, h, w = len(cams), cams.height, cams.width
    proj = project(gmap.means, gmap.log_scales, cams, cfg)
    opacity = torch.sigmoid(gmap.opacity_logits)
    colors = SH_C0 * gmap.sh0 + 0.5
    sprob = torch.sigmoid(gmap.semantic_logits)
    with torch.no_grad():
        raster = Raster(proj, opacity, _feat(colors, sprob), cams, cfg)
    f = lambda t: t.reshape(-1)  # noqa: E731
    rgb, dep, sem, acc, med = _Rasterize.apply(
        f(proj.u), f(proj.v), f(proj.var_u), f(proj.var_v), f(proj.z), opacity, colors, sprob, raster
    )
    return RenderOutput(rgb.reshape(vn, h, w, 3), dep.reshape(vn, h, w), sem.reshape(vn, h, w), acc.reshape(vn, h, w),
                        med.reshape(vn, h, w))


FISHER_FIELDS = ("means", "log_scales", "opacity_logits", "sh0", "semantic_logits", "visibility")


def fisher_numba(gmap: GaussianMap, cams: Cameras, w_rgb: float, w_depth: float, w_semantic: float,
                 cfg: RenderConfig) -> dict[str, torch.Tensor]:
    """Per camera and Gaussian: diag(J^T W J) of every parameter, and the visibility mass sum_p w_p (pixels).

    Returns tensors of shape (V, N, 3) (means, sh0) and (V, N) (the others), in the map's dtype.
    """
    check_map(gmap)
    dtype = gmap.dtype
    vn, n = len(cams), len(gmap)
    with torch.no_grad():
        g = gmap.detach()
        proj = project(g.means, g.log_scales, cams, cfg)
        feat = _feat(SH_C0 * g.sh0 + 0.5, torch.sigmoid(g.semantic_logits))
        r = Raster(proj, torch.sigmoid(g.opacity_logits), feat, cams, cfg)
    cd = lambda t: np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)  # noqa: E731
    rot = cd(cams.world_from_cam[:, :3, :3])
    lam = np.array([w_rgb, w_rgb, w_rgb, w_depth, w_semantic], dtype=np.float64)
    acc = np.zeros((r.nb, len(r.flat), 8))
    with _threads(r.threads):
        _k_fisher(*r.common(), rot, cd(cams.fx), cd(cams.fy), cd(cams.cx), cd(cams.cy), lam,
                  float(cfg.dilation_px2), SH_C0, acc)
    s = acc.sum(0) if r.nb > 1 else acc[0]
    full = np.zeros((vn * n, 8))
    full[r.flat] = s
    t = torch.from_numpy(full).to(dtype)
    sh = t[:, 5:6].expand(-1, 3)
    out = {
        "means": t[:, 0:3], "log_scales": t[:, 3], "opacity_logits": t[:, 4], "sh0": sh,
        "semantic_logits": t[:, 6], "visibility": t[:, 7],
    }
    return {k: (x.reshape(vn, n, 3).contiguous() if x.ndim == 2 else x.reshape(vn, n).contiguous()) for k, x in out.items()}


_WARM = False


def warm_up(force: bool = False) -> float:
    """Load (from the disk cache) or compile every kernel by running it on a tiny scene; once per process.

    Returns the seconds it took (0.0 if already warm). Call it at start-up (``GaussianMapper`` does),
    not inside a timed decision.
    """
    global _WARM
    if _WARM and not force:
        return 0.0
    t0 = time.perf_counter()
    from activegrasp_env.types import CameraIntrinsics

    gen = torch.Generator().manual_seed(0)
    n = 6
    g = GaussianMap(
        means=(torch.rand(n, 3, generator=gen, dtype=torch.float64) - 0.5) * 0.05 + torch.tensor([0, 0, 0.5]),
        log_scales=torch.full((n,), math.log(0.01), dtype=torch.float64),
        opacity_logits=torch.full((n,), 2.0, dtype=torch.float64),
        sh0=torch.zeros(n, 3, dtype=torch.float64),
        semantic_logits=torch.zeros(n, dtype=torch.float64),
    ).requires_grad_(True)
    cams = Cameras.from_poses(np.eye(4), CameraIntrinsics(8, 6, 10.0, 10.0, 4.0, 3.0), torch.float64)
    cfg = RenderConfig()
    out = render_numba(g, cams, cfg)
    (out.rgb.sum() + out.depth.sum() + out.semantic.sum() + out.alpha.sum()).backward()
    fisher_numba(g, cams, 1.0, 1.0, 1.0, cfg)
    many = Cameras.from_poses(np.stack([np.eye(4)] * 8), CameraIntrinsics(8, 6, 10.0, 10.0, 4.0, 3.0), torch.float64)
    fisher_numba(g, many, 1.0, 1.0, 1.0, cfg)  # the threaded item kernel (>= 8 views)
    _WARM = True
    return time.perf_counter() - t0


__all__ = ["FISHER_FIELDS", "fisher_numba", "num_bands", "render_numba", "warm_up"]
