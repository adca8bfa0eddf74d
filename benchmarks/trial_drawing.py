"""What a trial looked like, drawn for the results website: its views as thumbnails (colour and depth, the target
outlined), the executed grasp sketched into the last view, the candidate cap with the selector's scores, and the
page entry that holds them with the record it was drawn for.

The drawing is the same wherever it is made: by a worker at run time (``bench run --keep-views``,
:mod:`benchmarks.kept_views`) or when the site re-runs a recorded trial (:mod:`benchmarks.site.thumbnails`). This
module imports nothing of the runner or the site, so both can use it.
"""
from __future__ import annotations

import hashlib
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from activegrasp_env.geometry import grasp_sketch_points

from .view_sheet import SheetStyle, _tiles


def slug(text: str) -> str:
    """``text`` made file-name safe (runs of other characters become ``_``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "_"


COMPARED = ("outcome", "reason", "executed_index", "views")
"""Record fields a re-run must reproduce to count as the same episode (p_S is compared to 1e-6 besides)."""
CACHE_FORMAT = 2
"""Bumped when what a cached ``<method>.json`` holds changes (older ones are drawn again)."""


@dataclass(frozen=True)
class ThumbnailStyle:
    """How the thumbnails are drawn (the demo's view sheet style, :class:`benchmarks.view_sheet.SheetStyle`)."""

    scale: float = 0.5
    """Scale of each view (0.5: a 256 px view becomes a 128 px thumbnail)."""
    jpeg_quality: int = 85
    """JPEG quality of the thumbnails (1-95)."""
    grasp_rgb: tuple[int, int, int] = (255, 200, 0)
    """Colour of the executed grasp drawn into the last view (fingertips joined, approach line)."""
    approach_m: float = 0.06
    """Length of the approach line drawn behind the grasp centre, metres."""


def project(points: np.ndarray, pose: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pixel coordinates (N, 2), in front of the camera (N,)) of world points seen by a camera with world-from-
    camera ``pose`` (OpenCV) and intrinsics ``K`` (pixel centres at half-integers, as the unprojection)."""
    inv = np.linalg.inv(np.asarray(pose, dtype=np.float64))
    pc = np.asarray(points, dtype=np.float64) @ inv[:3, :3].T + inv[:3, 3]
    front = pc[:, 2] > 1e-6
    z = np.where(front, pc[:, 2], 1.0)
    uv = np.stack([K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]], axis=1) - 0.5
    return uv, front


def draw_grasp(tile: np.ndarray, row: Sequence[float], pose: np.ndarray, K: np.ndarray, scale: float,
               style: ThumbnailStyle) -> np.ndarray:
    """``tile`` (a view scaled by ``scale``) with the grasp drawn: a bar between the fingertips, a dot at the
    centre and the approach line; unchanged if the grasp is behind the camera."""
    uv, front = project(grasp_sketch_points(row, style.approach_m), pose, K)
    if not front.all():
        return tile
    uv = (uv + 0.5) * scale
    img = Image.fromarray(tile)
    d = ImageDraw.Draw(img)
    (a, b, c, back) = [tuple(map(float, x)) for x in uv]
    d.line([back, c], fill=(0, 0, 0), width=4)
    d.line([back, c], fill=style.grasp_rgb, width=2)
    d.line([a, b], fill=(0, 0, 0), width=5)
    d.line([a, b], fill=style.grasp_rgb, width=3)
    for x, y in (a, b):
        d.ellipse([x - 3, y - 3, x + 3, y + 3], fill=style.grasp_rgb, outline=(0, 0, 0))
    return np.asarray(img)


def compare(recorded: dict, rerun: dict) -> list[str]:
    """What differs between a record and its re-run (empty: the same episode)."""
    out = [f"{k}: recorded {recorded.get(k)!r}, re-run {rerun.get(k)!r}" for k in COMPARED
           if recorded.get(k) != rerun.get(k)]
    a, b = recorded.get("p_success"), rerun.get("p_success")
    if (a is None) != (b is None) or (a is not None and abs(float(a) - float(b)) > 1e-6):
        out.append(f"p_success: recorded {a!r}, re-run {b!r}")
    return out


def _cap(obs: dict, chosen: list[int], scores: list) -> dict:
    """The candidate cap seen from above: each candidate's (x, y) offset from the point they look at (mm),
    whether it was reachable, the views chosen, and the selector's scores per choice (None: no scores)."""
    poses = np.asarray(obs["candidate_poses"], dtype=np.float64)
    centre = np.asarray(obs["candidate_centre"], dtype=np.float64)
    reach = np.asarray(obs["candidate_mask"], dtype=bool).copy()
    reach[[c for c in chosen if 0 <= c < len(reach)]] = True  # visited candidates were reachable
    xy = np.round((poses[:, :2, 3] - centre[:2]) * 1000).astype(int)
    valid_pose = np.abs(poses).sum(axis=(1, 2)) > 0
    return {"xy": xy.tolist(), "reachable": (reach & valid_pose).astype(int).tolist(), "chosen": list(chosen),
            "scores": [None if s is None else [None if not math.isfinite(v) else round(float(v), 5) for v in s]
                       for s in scores]}


def file_stem(method: str) -> str:
    """The file-name stem of a method's drawings: its name made file-safe, and a short digest of the name itself
    (two names that read alike, ``random+ebm`` and ``random_ebm``, get different files)."""
    return f"{slug(method)}-{hashlib.sha1(method.encode()).hexdigest()[:6]}"


def stamp(record: dict) -> dict:
    """What a cached drawing must match to be reused for ``record``."""
    return {"format": CACHE_FORMAT, "method": record["method"], "trial": int(record["trial"]),
            "seed": record.get("seed"), "outcome": record.get("outcome"), "views": record.get("views"),
            "protocol_hash": record.get("protocol_hash")}


def draw_entry(rec: dict, rerun: dict, ep, style: ThumbnailStyle) -> tuple[dict, dict[str, bytes]]:
    """The page entry of one episode and its thumbnails: (entry, JPEG file name -> bytes). The entry's views name
    their files as in the dict; :func:`write_entry` puts them in a folder. ``rerun`` is the episode's own record
    (the re-run's, or the record itself when drawn at run time)."""
    from activegrasp_env.observation import views_from_observation

    slug = file_stem(rec["method"])
    obs = ep.observation
    entry: dict = {"stamp": stamp(rec), "views": [], "differences": compare(rec, rerun),
                   "rerun": {k: rerun.get(k) for k in ("outcome", "reason", "p_success", "executed_index", "views")}}
    images: dict[str, bytes] = {}
    if obs is None:  # the episode stopped before its grasp decision (an error record)
        entry["error"] = rerun.get("reason") or "the re-run stopped before the grasp"
        return entry, images
    views = views_from_observation(obs)
    sheet = SheetStyle(scale=style.scale)
    K = np.asarray(obs["intrinsics"], dtype=np.float64)
    k = int((ep.end or {}).get("executed_index", -1))
    grasp = ep.grasps[k] if ep.grasps is not None and 0 <= k < len(ep.grasps) else None
    n_init = len(views) - len(ep.chosen_views) + len(ep.view_rejections)
    for i, view in enumerate(views):
        rgb, depth = _tiles(view, sheet)
        last = i == len(views) - 1
        if last and grasp is not None:
            rgb = draw_grasp(rgb, grasp, view.pose, K, style.scale, style)
            depth = draw_grasp(depth, grasp, view.pose, K, style.scale, style)
        files = {}
        for kind, tile in (("rgb", rgb), ("depth", depth)):
            name = f"{slug}_{i}_{kind}.jpg"
            buf = io.BytesIO()
            Image.fromarray(tile).save(buf, format="JPEG", quality=style.jpeg_quality, optimize=True)
            images[name] = buf.getvalue()
            files[kind] = name
        label = f"initial {i + 1}" if i < n_init else f"view {i - n_init + 1}"
        entry["views"].append({**files, "label": label + (" + grasp" if last and grasp is not None else "")})
    entry["cap"] = _cap(obs, list(ep.chosen_views), list(ep.view_scores))
    entry["grasp_drawn"] = grasp is not None
    return entry, images


def write_entry(entry: dict, images: dict[str, bytes], folder: Path, out: Path) -> dict:
    """Write ``images`` into ``folder`` and return ``entry`` with its views' files named relative to ``out`` (the
    site folder); the entry itself is the caller's to save (last, so an entry on disk has all its images)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in images.items():
        (folder / name).write_bytes(data)
    rel = folder.relative_to(out).as_posix()
    views = [{**v, "rgb": f"{rel}/{v['rgb']}", "depth": f"{rel}/{v['depth']}"} for v in entry.get("views", [])]
    return {**entry, "views": views}
