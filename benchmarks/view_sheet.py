"""Contact sheets of RGB-D views as one PNG that a person can read at a glance.

Each view is shown as its colour image and its depth image, with the **target's mask outlined** on
both (the target is the object the episode must grasp). Depth is colour-mapped over a fixed working
range (default 0.2-1.0 m, the distances at which the wrist camera sees the table; nearer or farther is
clipped) with a labelled colour bar; black means no return.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from activegrasp_env.types import RGBDView


@dataclass(frozen=True)
class SheetStyle:
    """How a sheet is drawn."""

    depth_range: tuple[float, float] = (0.2, 1.0)
    """Metres mapped onto the colour map (values outside are clipped); no-return pixels are black."""
    colormap: str = "viridis"
    """Matplotlib colour map of depth (near = dark purple, far = yellow for viridis)."""
    outline_rgb: tuple[int, int, int] = (255, 40, 200)
    """Colour of the target-mask outline (magenta: it stands out against the table and viridis)."""
    outline_px: int = 2
    """Thickness of the outline, pixels of the sheet (a 1-pixel black rim is drawn outside it)."""
    scale: float = 1.0
    """Scale of each image tile (0.5 halves a 256 px view to 128 px)."""
    font_size: int = 14
    """Label text size, pixels."""


def depth_to_rgb(depth: np.ndarray, lo: float = 0.2, hi: float = 1.0, colormap: str = "viridis") -> np.ndarray:
    """Colour-map a metric depth image over [lo, hi] metres (clipped); no-return pixels (inf, NaN, <= 0) black."""
    from matplotlib import colormaps

    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    d = np.clip((np.where(valid, depth, hi) - lo) / (hi - lo), 0, 1)
    rgb = (colormaps[colormap](d)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def _shift_all(m: np.ndarray, op) -> np.ndarray:
    """``op`` of ``m`` and its four 4-neighbour shifts (False outside the image)."""
    p = np.pad(m, 1, constant_values=False)
    return op.reduce([p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])


def mask_outline(mask: np.ndarray, thickness: int = 2) -> np.ndarray:
    """Boolean image of the pixels on the boundary of ``mask`` (inside it, ``thickness`` pixels wide)."""
    m = np.asarray(mask, dtype=bool)
    inner = m.copy()
    for _ in range(max(1, int(thickness))):
        inner = _shift_all(inner, np.logical_and)
    return m & ~inner


def mask_halo(mask: np.ndarray, thickness: int = 1) -> np.ndarray:
    """Boolean image of the ``thickness`` pixels just outside ``mask`` (a dark rim that makes an outline stand out)."""
    m = np.asarray(mask, dtype=bool)
    outer = m.copy()
    for _ in range(max(1, int(thickness))):
        outer = _shift_all(outer, np.logical_or)
    return outer & ~m


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _tiles(view: RGBDView, style: SheetStyle) -> tuple[np.ndarray, np.ndarray]:
    """(colour tile, depth tile) of one view, scaled, each with the target outlined (drawn after scaling,
    so the outline keeps its thickness)."""
    rgb = np.asarray(view.rgb, dtype=np.uint8)
    depth = depth_to_rgb(view.depth, *style.depth_range, colormap=style.colormap)
    mask = np.asarray(view.target_mask, dtype=bool)
    if style.scale != 1.0:
        h, w = rgb.shape[:2]
        size = (max(1, round(w * style.scale)), max(1, round(h * style.scale)))
        rgb = np.asarray(Image.fromarray(rgb).resize(size, Image.Resampling.BOX))
        depth = np.asarray(Image.fromarray(depth).resize(size, Image.Resampling.BOX))
        mask = np.asarray(Image.fromarray(mask.astype(np.uint8) * 255).resize(size, Image.Resampling.BOX)) >= 128
    rgb, depth = rgb.copy(), depth.copy()
    edge, halo = mask_outline(mask, style.outline_px), mask_halo(mask, 1)
    for tile in (rgb, depth):
        tile[halo] = (0, 0, 0)
        tile[edge] = style.outline_rgb
    return rgb, depth


def _legend(width: int, style: SheetStyle, font) -> Image.Image:
    """A strip with the depth colour bar (labelled in metres) and what black and the outline mean."""
    from matplotlib import colormaps

    lo, hi = style.depth_range
    pad = 8
    text_h = style.font_size + 4
    img = Image.new("RGB", (width, 2 * text_h + 24), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    label = "depth:"
    x0 = pad + int(draw.textlength(label, font=font)) + 6
    bar_w = max(60, min(360, width // 2 - x0))
    ramp = (colormaps[style.colormap](np.linspace(0, 1, bar_w))[:, :3] * 255).astype(np.uint8)
    bar = np.repeat(ramp[None], 14, axis=0)
    draw.text((pad, pad), label, fill=(0, 0, 0), font=font)
    img.paste(Image.fromarray(bar), (x0, pad + 2))
    for frac in (0.0, 0.5, 1.0):
        v = lo + frac * (hi - lo)
        t = f"{v:.1f} m" if frac in (0.0, 1.0) else f"{v:.1f}"
        tx = x0 + int(frac * (bar_w - 1)) - int(draw.textlength(t, font=font) * frac)
        draw.line([(x0 + int(frac * (bar_w - 1)), pad + 16), (x0 + int(frac * (bar_w - 1)), pad + 19)], fill=(0, 0, 0))
        draw.text((tx, pad + 20), t, fill=(0, 0, 0), font=font)
    x = x0 + bar_w + 18
    draw.rectangle([x, pad + 2, x + 14, pad + 16], fill=(0, 0, 0))
    x += 20
    draw.text((x, pad), "no return", fill=(0, 0, 0), font=font)
    x += int(draw.textlength("no return", font=font)) + 18
    if x + 120 < width:
        draw.rectangle([x, pad + 2, x + 14, pad + 16], outline=style.outline_rgb, width=3)
        draw.text((x + 20, pad), "target outline", fill=(0, 0, 0), font=font)
    return img


def save_episode_sheet(
    episodes: Sequence[Sequence[RGBDView]],
    path: str | Path,
    titles: Sequence[str] | None = None,
    column_labels: Sequence[Sequence[str]] | None = None,
    style: SheetStyle | None = None,
) -> Path:
    """Write one block per episode: a title line, then each view as a column (colour above, depth below,
    the target outlined on both), and a legend with the depth colour bar at the bottom.

    ``column_labels[e][i]`` labels view ``i`` of episode ``e`` (default: "initial 1", "initial 2", "view 1", ...).
    """
    if not episodes or not any(episodes):
        raise ValueError("no views to draw")
    style = style or SheetStyle()
    font = _font(style.font_size)
    blocks = []
    for e, views in enumerate(episodes):
        if not views:
            continue
        tiles = [_tiles(v, style) for v in views]
        th, tw = tiles[0][0].shape[:2]
        blocks.append((e, views, tiles, th, tw))
    cols = max(len(b[1]) for b in blocks)
    th, tw = blocks[0][3], blocks[0][4]
    gap = 4
    text_h = style.font_size + 6
    width = cols * tw + (cols - 1) * gap
    block_h = 2 * text_h + 2 * th + gap
    legend = _legend(width, style, font)
    sheet = Image.new("RGB", (width, len(blocks) * (block_h + gap) + legend.height), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for b, (e, views, tiles, _, _) in enumerate(blocks):
        y = b * (block_h + gap)
        title = titles[e] if titles else f"episode {e}"
        draw.text((2, y + 2), title, fill=(0, 0, 0), font=font)
        labels = column_labels[e] if column_labels else [
            f"initial {i + 1}" if i < 2 else f"view {i - 1}" for i in range(len(views))
        ]
        for c, (rgb, depth) in enumerate(tiles):
            x = c * (tw + gap)
            draw.text((x + 2, y + text_h + 1), labels[c], fill=(60, 60, 60), font=font)
            sheet.paste(Image.fromarray(rgb), (x, y + 2 * text_h))
            sheet.paste(Image.fromarray(depth), (x, y + 2 * text_h + th + gap))
    sheet.paste(legend, (0, sheet.height - legend.height))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path, optimize=True)
    return path
