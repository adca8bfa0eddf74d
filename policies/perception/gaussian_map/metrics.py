"""Quality metrics of a rendered map against an observed RGB-D view."""
from __future__ import annotations

import math

import numpy as np
import torch

from activegrasp_env.types import RGBDView

from .cameras import Cameras, check_view
from .config import RenderConfig
from .gaussians import GaussianMap
from .backend import render


@torch.no_grad()
def evaluate_view(
    gmap: GaussianMap, view: RGBDView, render_cfg: RenderConfig = RenderConfig(), min_alpha: float = 0.5
) -> dict[str, float]:
    """PSNR, target depth error, semantic IoU and coverage of ``gmap`` rendered at ``view``."""
    check_view(view)
    out = render(gmap.detach(), Cameras.from_views([view], gmap.dtype), render_cfg)
    rgb = out.rgb[0].clamp(0, 1).double().numpy()
    depth = out.normalized_depth(min_alpha)[0].double().numpy()
    mdepth = out.median_depth[0].double().numpy()
    sem = out.semantic[0].double().numpy()
    gt_rgb = np.asarray(view.rgb, dtype=np.float64) / 255.0
    gt_d = np.asarray(view.depth, dtype=np.float64)
    mask = np.asarray(view.target_mask, dtype=bool)
    valid = np.isfinite(gt_d)
    mse = float(np.mean((rgb[valid] - gt_rgb[valid]) ** 2)) if valid.any() else math.nan
    on_t = mask & valid
    both = on_t & np.isfinite(depth)
    err = np.abs(depth[both] - gt_d[both])
    vd = valid & np.isfinite(depth)
    both_m = on_t & np.isfinite(mdepth)
    err_m = np.abs(mdepth[both_m] - gt_d[both_m])
    pred = sem > 0.5
    inter, union = float((pred & mask).sum()), float((pred | mask).sum())
    return {
        "psnr": 10.0 * math.log10(1.0 / max(mse, 1e-12)) if math.isfinite(mse) else math.nan,
        "depth_median_abs_err_target": float(np.median(err)) if err.size else math.nan,
        "median_depth_median_abs_err_target": float(np.median(err_m)) if err_m.size else math.nan,
        "depth_median_abs_err_all": float(np.median(np.abs(depth[vd] - gt_d[vd]))) if vd.any() else math.nan,
        "target_coverage": float(both.sum() / max(on_t.sum(), 1)),
        "semantic_iou": inter / union if union > 0 else math.nan,
    }
