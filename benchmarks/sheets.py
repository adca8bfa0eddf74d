"""Contact sheets of RGB-D views (colour, depth, target mask) as one PNG."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from activegrasp_env.types import RGBDView


def depth_to_rgb(depth: np.ndarray, lo: float = 0.2, hi: float = 1.0) -> np.ndarray:
    """Colour-map a metric depth image (viridis; no-hit pixels black)."""
    from matplotlib import colormaps

    d = np.clip((np.nan_to_num(depth, posinf=hi) - lo) / (hi - lo), 0, 1)
    rgb = (colormaps["viridis"](d)[..., :3] * 255).astype(np.uint8)
    rgb[~np.isfinite(depth)] = 0
    return rgb


def save_view_sheet(views: Sequence[RGBDView], path: str | Path, titles: Sequence[str] | None = None) -> Path:
    """Write one row per view (RGB | depth | RGB with the target mask tinted) into a PNG."""
    if not views:
        raise ValueError("no views to draw")
    rows = []
    for i, v in enumerate(views):
        tint = v.rgb.copy()
        tint[v.target_mask] = (0.5 * tint[v.target_mask] + [127, 0, 0]).astype(np.uint8)
        row = Image.fromarray(np.hstack([v.rgb, depth_to_rgb(v.depth), tint]))
        if titles:
            ImageDraw.Draw(row).text((4, 4), titles[i], fill=(255, 255, 255))
        rows.append(np.asarray(row))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.vstack(rows)).save(path)
    return path


def save_episode_sheet(episodes: Sequence[Sequence[RGBDView]], path: str | Path, titles: Sequence[str] | None = None) -> Path:
    """Write one row per episode; each view is a column (RGB with the target tinted, depth below)."""
    if not episodes or not any(episodes):
        raise ValueError("no views to draw")
    cols = max(len(e) for e in episodes)
    h, w = episodes[0][0].rgb.shape[:2]
    sheet = np.zeros((len(episodes) * 2 * h, cols * w, 3), np.uint8)
    for r, views in enumerate(episodes):
        for c, v in enumerate(views):
            tint = v.rgb.copy()
            tint[v.target_mask] = (0.5 * tint[v.target_mask] + [127, 0, 0]).astype(np.uint8)
            sheet[2 * r * h : (2 * r + 1) * h, c * w : (c + 1) * w] = tint
            sheet[(2 * r + 1) * h : (2 * r + 2) * h, c * w : (c + 1) * w] = depth_to_rgb(v.depth)
    img = Image.fromarray(sheet)
    if titles:
        draw = ImageDraw.Draw(img)
        for r, t in enumerate(titles):
            draw.text((4, 2 * r * h + 4), t, fill=(255, 255, 255))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path
