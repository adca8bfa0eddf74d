"""Exact diagonal Fisher information diag(J^T W J) of the rendered image w.r.t. the map parameters.

J is the Jacobian of the rendered outputs of one camera (3 colour channels, expected depth, and
optionally the target probability; every pixel) w.r.t. the Gaussian parameters; W holds the channel
weights of ``FisherConfig``. The Fisher is computed analytically per (pixel, Gaussian) pair from the
compositing quantities of ``render_torch.py``; since each Gaussian appears at most once in a pixel's
list, the pair derivative IS d(out_p)/d(theta_i), and squaring and summing over pixels is exact
(no stochastic estimator). See ``docs/gaussian_map.md`` for the derivation.

Per pair (pixel p, Gaussian k in front-to-back order, feature f_k per channel):

    out = sum_k f_k alpha_k T_k,   T_k = prod_{j<k} (1 - alpha_j)
    d out / d alpha_k = f_k T_k - R_k / (1 - alpha_k),   R_k = sum_{j>k} f_j alpha_j T_j

(the sums run over the pixel's composited Gaussians, i.e. those before early termination), and
``alpha_k = o_k exp(-q/2)`` (zero derivative where the 0.99 cap is active). The expected depth has
the extra direct term ``w_k dz_k/dmu``.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from activegrasp_env.threads import torch_threads
from activegrasp_env.types import CameraIntrinsics, RGBDView

from .cameras import Cameras, scaled_intrinsics
from .config import FisherConfig, RenderConfig
from .gaussians import PARAM_NAMES, SH_C0, GaussianMap
from .render_torch import iter_pairs


def fisher_diagonal(
    gmap: GaussianMap,
    cams: Cameras,
    cfg: FisherConfig = FisherConfig(),
    render_cfg: RenderConfig = RenderConfig(),
    visibility: bool = False,
) -> dict[str, torch.Tensor]:
    """Per camera, diag(J^T W J) for the means ((V, N, 3)) and, if ``cfg.all_params``, every other parameter.

    With ``visibility=True`` the dict also holds ``"visibility"`` ((V, N)): each Gaussian's composited weight
    summed over the camera's pixels (0 where it is culled, skipped or early-terminated everywhere).
    ``render_cfg.backend`` picks the compiled kernel ("numba", default) or the pure-PyTorch reference ("torch").
    """
    if render_cfg.backend == "numba":
        from .raster_numba import fisher_numba

        with torch_threads(cfg.num_threads):
            f = fisher_numba(gmap, cams, cfg.w_rgb, cfg.w_depth, cfg.w_semantic, render_cfg)
        keys = (PARAM_NAMES if cfg.all_params else ("means",)) + (("visibility",) if visibility else ())
        return {k: f[k] for k in keys}
    return fisher_reference(gmap, cams, cfg, render_cfg, visibility)


def fisher_reference(
    gmap: GaussianMap,
    cams: Cameras,
    cfg: FisherConfig = FisherConfig(),
    render_cfg: RenderConfig = RenderConfig(),
    visibility: bool = False,
) -> dict[str, torch.Tensor]:
    """The pure-PyTorch reference of ``fisher_diagonal`` (whatever ``render_cfg.backend`` says)."""
    dtype = gmap.dtype
    n, vn = len(gmap), len(cams)
    out = {"means": torch.zeros(vn * n, 3, dtype=dtype)}
    if visibility:
        out["visibility"] = torch.zeros(vn * n, dtype=dtype)
    if cfg.all_params:
        out.update(
            log_scales=torch.zeros(vn * n, dtype=dtype),
            opacity_logits=torch.zeros(vn * n, dtype=dtype),
            sh0=torch.zeros(vn * n, 3, dtype=dtype),
            semantic_logits=torch.zeros(vn * n, dtype=dtype),
        )
    use_sem = cfg.w_semantic != 0.0
    with torch.no_grad(), torch_threads(cfg.num_threads):
        g = gmap.detach()
        colors, sprob, opac = g.colors, g.semantic_probs, g.opacities
        rot = cams.world_from_cam[:, :3, :3].to(dtype)
        fx, fy = cams.fx.to(dtype), cams.fy.to(dtype)
        cx, cy = cams.cx.to(dtype), cams.cy.to(dtype)
        lam = [cfg.w_rgb] * 3 + [cfg.w_depth] + ([cfg.w_semantic] if use_sem else [])
        lam_t = torch.tensor(lam, dtype=dtype)
        non_depth = torch.ones(len(lam), dtype=torch.bool)
        non_depth[3] = False
        d = render_cfg.dilation_px2
        for _, flat, pr in iter_pairs(g, cams, render_cfg):
            if pr.pix.numel() == 0:
                continue
            take = lambda t, i: t.index_select(0, i)  # noqa: E731
            z = take(flat["z"], pr.flat)
            feats = [take(colors, pr.gid), z[:, None]] + ([take(sprob, pr.gid)[:, None]] if use_sem else [])
            f = torch.cat(feats, 1)  # (n, B): features composited per channel
            w = pr.w
            cs = torch.cumsum((f * w[:, None]).double(), 0)
            suffix = (take(cs, pr.seg_end) - cs).to(dtype)  # R_k: sum over later composited Gaussians of the pixel
            active = (pr.alpha_raw <= render_cfg.alpha_max).to(dtype)  # the 0.99 cap kills d alpha
            dod_a = (f * pr.T[:, None] - suffix / (1.0 - pr.alpha)[:, None]) * active[:, None]
            # alpha = o exp(-q/2), q = du^2/Vu + dv^2/Vv, du = px - u
            vu, vv = take(flat["var_u"], pr.flat), take(flat["var_v"], pr.flat)
            a = pr.alpha_raw
            g_u = a * pr.du / vu  # d alpha / d u
            g_v = a * pr.dv / vv  # d alpha / d v
            h_s = 0.5 * a * (pr.du**2 / vu**2 * (vu - d) + pr.dv**2 / vv**2 * (vv - d))  # sum_V dalpha/dV * (V - d)
            vw = pr.view
            zinv = 1.0 / z
            u_c = take(flat["u"], pr.flat) - take(cx, vw)
            v_c = take(flat["v"], pr.flat) - take(cy, vw)
            # camera frame: du/dx = fx/z, du/dz = -(u - cx)/z, dV/dz = -2 (V - d)/z
            dac = torch.stack(
                [g_u * take(fx, vw) * zinv, g_v * take(fy, vw) * zinv, -(g_u * u_c + g_v * v_c + 2.0 * h_s) * zinv], 1
            )
            jd = dod_a[:, 3:4] * dac  # depth channel, plus its direct term w * dz/dp_c = w e_z
            jd[:, 2] += w
            s_nd = (lam_t[non_depth][None] * dod_a[:, non_depth] ** 2).sum(1)
            # world frame: d p_c / d mu = R^T, so grad_mu = R grad_c; pairs are sorted by view -> slices
            daw = torch.empty_like(dac)
            jdw = torch.empty_like(jd)
            counts = torch.bincount(vw, minlength=vn).tolist()
            s0 = 0
            for vi, c in enumerate(counts):
                if c:
                    daw[s0 : s0 + c] = dac[s0 : s0 + c] @ rot[vi].T
                    jdw[s0 : s0 + c] = jd[s0 : s0 + c] @ rot[vi].T
                    s0 += c
            idx = vw * n + pr.gid
            out["means"].index_add_(0, idx, s_nd[:, None] * daw**2 + cfg.w_depth * jdw**2)
            if visibility:
                out["visibility"].index_add_(0, idx, w)
            if cfg.all_params:
                s_all = (lam_t[None] * dod_a**2).sum(1)
                da_dl = 2.0 * h_s  # dV/dlog s = 2 (V - d)
                da_do = a * (1.0 - take(opac, pr.gid))
                out["log_scales"].index_add_(0, idx, s_all * da_dl**2)
                out["opacity_logits"].index_add_(0, idx, s_all * da_do**2)
                out["sh0"].index_add_(0, idx, (cfg.w_rgb * (SH_C0 * w) ** 2)[:, None].expand(-1, 3))
                if use_sem:
                    sp = take(sprob, pr.gid)
                    out["semantic_logits"].index_add_(0, idx, cfg.w_semantic * (w * sp * (1.0 - sp)) ** 2)
    return {k: (v.reshape(vn, n, 3) if v.ndim == 2 else v.reshape(vn, n)) for k, v in out.items()}


def candidate_cameras(
    poses: np.ndarray | Sequence[np.ndarray], intrinsics: CameraIntrinsics, width: int, dtype: torch.dtype
) -> Cameras:
    """Cameras at ``poses`` with ``intrinsics`` resampled to ``width`` (the reduced candidate resolution)."""
    return Cameras.from_poses(poses, scaled_intrinsics(intrinsics, width), dtype)


def candidate_fisher(
    gmap: GaussianMap,
    poses: np.ndarray | Sequence[np.ndarray],
    intrinsics: CameraIntrinsics,
    cfg: FisherConfig = FisherConfig(),
    render_cfg: RenderConfig = RenderConfig(),
) -> dict[str, torch.Tensor]:
    """Diagonal Fisher of every candidate pose, rendered at ``cfg.candidate_width``; tensors lead with V."""
    return fisher_diagonal(gmap, candidate_cameras(poses, intrinsics, cfg.candidate_width, gmap.dtype), cfg, render_cfg)


def training_precision(
    gmap: GaussianMap,
    views: Sequence[RGBDView],
    cfg: FisherConfig = FisherConfig(),
    render_cfg: RenderConfig = RenderConfig(),
) -> dict[str, torch.Tensor]:
    """H_D = sum over the taken views of diag(J^T W J) + prior_precision * I, at the current map.

    The views are rendered at ``cfg.precision_width``. Besides the parameters, the dict holds
    ``"visibility"`` ((N,): composited weight summed over all taken views' pixels) and ``"constrained"``
    ((N,) 0/1: visibility >= ``cfg.min_visibility``), which ``information_gain`` uses to leave out the
    Gaussians no taken view constrains.
    """
    if len(views) == 0:
        raise ValueError("need at least one taken view")
    out: dict[str, torch.Tensor] = {}
    # views may differ in intrinsics: group by image size after resampling to the precision width
    groups: dict[tuple, list] = {}
    for v in views:
        k = scaled_intrinsics(v.intrinsics, cfg.precision_width)
        groups.setdefault((k.width, k.height), []).append((v.pose, k))
    for items in groups.values():
        cams = Cameras.from_poses([p for p, _ in items], items[0][1], gmap.dtype)
        ks = [k for _, k in items]
        cams.fx = torch.tensor([k.fx for k in ks], dtype=gmap.dtype)
        cams.fy = torch.tensor([k.fy for k in ks], dtype=gmap.dtype)
        cams.cx = torch.tensor([k.cx for k in ks], dtype=gmap.dtype)
        cams.cy = torch.tensor([k.cy for k in ks], dtype=gmap.dtype)
        for name, f in fisher_diagonal(gmap, cams, cfg, render_cfg, visibility=True).items():
            out[name] = out.get(name, 0) + f.sum(0)
    res = {k: v + cfg.prior_precision for k, v in out.items() if k != "visibility"}
    res["visibility"] = out["visibility"]
    res["constrained"] = (out["visibility"] >= cfg.min_visibility).to(gmap.dtype)
    return res


def information_gain(
    candidate: dict[str, torch.Tensor],
    precision: dict[str, torch.Tensor],
    weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """(V,) FisherRF score: sum over parameters of H_candidate / H_D (trace of H_D^-1 H_cand, diagonal).

    Per Gaussian i the terms are multiplied by ``precision["constrained"][i]`` when present (the Gaussians no
    taken view constrains are left out; see ``FisherConfig.min_visibility``) and by ``weights[i]`` ((N,), e.g.
    ``grasp_weights``: the grasp-weighted score) when given.
    """
    total = None
    mask = precision.get("constrained")
    if weights is not None:
        weights = torch.as_tensor(weights, dtype=next(iter(candidate.values())).dtype)
        mask = weights if mask is None else mask * weights
    for name, f in candidate.items():
        if name not in PARAM_NAMES:
            continue
        r = f / precision[name][None]
        if mask is not None:
            r = r * (mask[None, :, None] if r.ndim == 3 else mask[None])
        s = r.reshape(f.shape[0], -1).sum(1)
        total = s if total is None else total + s
    if total is None:
        raise ValueError("empty Fisher dictionary")
    return total


def grasp_weights(gmap: GaussianMap, points) -> torch.Tensor:
    """(N,) per-Gaussian weights of the grasp-weighted score: 1 on the Gaussians that are foreground grasp points
    (``points``: a ``points.GraspPoints`` of this map; each Gaussian counts once however often FPS repeats it),
    0 elsewhere. ``information_gain(F, H_D, grasp_weights(gmap, gp))`` is the information the candidate
    brings about the points the grasp model consumes."""
    w = torch.zeros(len(gmap), dtype=gmap.dtype)
    w[torch.unique(points.foreground_index)] = 1.0
    return w
