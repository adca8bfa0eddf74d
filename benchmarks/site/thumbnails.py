"""Re-running recorded trials to draw what each method saw: the page's view thumbnails and candidate caps.

Records keep what a method chose (candidate indices, the outcome, p_S), not the images. The runner is
deterministic on one host (same protocol, method and seed -> the same observations and outcome; docs/benchmark.md,
"Across hosts"), so a recorded trial is run again here, with the same :class:`~benchmarks.trial_worker.TrialWorker`
the runner uses, and its :class:`~policies.episode.Episode` gives the views, the candidate poses, the selector's
scores and the executed grasp. The re-run's outcome is compared with the record's: on the host that made the
records they agree; on another host (another CPU's vector kernels, other library versions) the episode may take
other views and end otherwise, and the page says so beside that method's thumbnails instead of hiding it.

Each (trial, method) is kept in ``thumbs/<group>/<trial>/<method>.json`` with its images; a later build with the
same records reuses it (the record's seed, outcome and views must match what it was drawn for).
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from activegrasp_env.geometry import grasp_sketch_points

from ..view_sheet import SheetStyle, _tiles
from .data import Group, _slug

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
    return f"{_slug(method)}-{hashlib.sha1(method.encode()).hexdigest()[:6]}"


def _stamp(record: dict) -> dict:
    """What a cached drawing must match to be reused for ``record``."""
    return {"format": CACHE_FORMAT, "method": record["method"], "trial": int(record["trial"]),
            "seed": record.get("seed"), "outcome": record.get("outcome"), "views": record.get("views"),
            "protocol_hash": record.get("protocol_hash")}


def render_group(group: Group, trials: Sequence[int], out: Path, style: ThumbnailStyle | None = None,
                 progress: bool = True, methods: Sequence[str] | None = None,
                 workers: int = 1) -> tuple[dict, list[str]]:
    """Re-run ``trials`` of every method of ``group`` (or of ``methods``) and draw them under ``out/thumbs/<group>/``.

    The re-runs are a run with kept views (:mod:`benchmarks.kept_views`) through the runner's backends: in this
    process (``workers`` 1) or in that many spawned worker processes. Returns (renders: trial -> method -> what the
    page shows, notes: why something was not drawn or differs). Nothing here raises for a trial: a method that
    cannot be built here, or a protocol file that changed since the run, becomes a note."""
    style = style or ThumbnailStyle()
    renders: dict[str, dict] = {}
    notes: list[str] = []
    by_key = {(r["method"], int(r["trial"])): r for r in group.records}
    root = out / "thumbs" / group.key
    for t, m, entry in cached_entries(root, out, by_key):  # drawn by an earlier build, for these very records
        renders.setdefault(str(t), {})[m] = entry
    order = [m for m in group.methods if methods is None or m in methods]
    todo = [(t, m) for t in trials for m in order if (m, t) in by_key and m not in renders.get(str(t), {})]
    if not todo:
        return renders, notes
    setup, trial_list, why = _worker(group, style)
    if setup is None:
        notes.append(f"no thumbnails drawn: {why}")
        return renders, notes
    from tqdm import tqdm

    from ..backends import run_inline, run_processes
    from ..host import record_bits_key
    from ..kept_views import KEPT_KEY
    from ..methods import parse_method
    from ..records import package_version

    here = (setup.context.host_facts or {}).get("bits_key")  # as the runner records it (1 torch thread)
    if group.version != package_version():
        notes.append(f"the records were made by version {group.version}, the thumbnails by {package_version()}: "
                     "the re-runs may differ from the records")
    units, bad_methods, names = [], {}, {}
    for t, m in todo:
        if m in bad_methods:
            continue
        try:
            method = parse_method(m)
        except (ValueError, FileNotFoundError) as e:
            bad_methods[m] = str(e)
            notes.append(f"{m}: no thumbnails (the method cannot be built here: {e})")
            continue
        if not 0 <= t < len(trial_list):
            notes.append(f"trial {t} is not in the protocol file's {len(trial_list)} trials")
            continue
        units.append((method, trial_list[t]))
        names[method.name, t] = m  # the record's own name (a parsed name may be spelt otherwise)
    stream = run_inline(units, setup) if workers <= 1 else run_processes(units, setup, min(workers, len(units)))
    try:
        for rerun in tqdm(stream, total=len(units), desc=f"thumbnails {group.protocol}", unit="trial",
                          disable=not progress, file=sys.stderr):
            t = int(rerun["trial"])
            m = names[rerun["method"], t]
            rec, kept = by_key[m, t], rerun.pop(KEPT_KEY, None) or {}
            if "entry" not in kept:  # the worker died, or could not draw
                entry, images = {"views": [], "error": kept.get("error") or rerun.get("reason") or "no drawing"}, {}
            else:
                entry, images = kept["entry"], kept["images"]
            entry.update(stamp=_stamp(rec), differences=compare(rec, rerun),
                         rerun={k: rerun.get(k) for k in ("outcome", "reason", "p_success", "executed_index", "views")})
            entry = write_entry(entry, images, root / str(t), out)
            key = record_bits_key(rec)
            entry["host"] = "unrecorded" if key is None else "same" if key == here else "other"
            (root / str(t) / f"{file_stem(m)}.json").write_text(json.dumps(entry))
            renders.setdefault(str(t), {})[m] = entry
    finally:
        if hasattr(stream, "close"):
            stream.close()
    return renders, notes


def cached_entries(root: Path, out: Path, by_key: dict) -> list[tuple[int, str, dict]]:
    """(trial, method, page entry) of the drawings under ``root`` that match a record of ``by_key`` ((method, trial)
    -> record) and whose images are all there; others (older records, another format) are ignored."""
    found = []
    for f in sorted(root.glob("*/*.json")) if root.is_dir() else []:
        try:
            entry = json.loads(f.read_text())
            t, m = int(entry["stamp"]["trial"]), entry["stamp"]["method"]
        except (ValueError, KeyError, TypeError):
            continue
        rec = by_key.get((m, t))
        if rec is None or entry["stamp"] != _stamp(rec) or f.parent.name != str(t) or f.stem != file_stem(m):
            continue
        if all((out / v[k]).is_file() for v in entry.get("views", []) for k in ("rgb", "depth")):
            found.append((t, m, entry))
    return found


def _worker(group: Group, style: ThumbnailStyle):
    """(the :class:`~benchmarks.backends.WorkerSetup` of the re-runs, the protocol's trials, None) for the group's
    protocol, or (None, None, why not)."""
    from ..backends import WorkerSetup
    from ..protocol import ProtocolError, load_protocol, protocol_hash, trial_list
    from ..records import RunContext, package_version
    from ..runner import host_facts_for

    try:
        proto = load_protocol(group.protocol)
        trials = trial_list(proto)
    except (ProtocolError, OSError, ValueError) as e:
        return None, None, f"protocol {group.protocol!r} cannot be loaded here ({e})"
    digest = protocol_hash(proto, trials)
    if group.protocol_hash is not None and digest != group.protocol_hash:
        return None, None, (f"the protocol file {proto.source} now has hash {digest}, the records {group.protocol_hash}: "
                            "its trials changed since the run, so re-running them would show other episodes")
    context = RunContext(proto.name, digest, len(trials), package_version(), proto.renderer, host_facts_for(1))
    return WorkerSetup(proto, digest, len(trials), 1, {}, context, keep_views=style), trials, None


def draw_entry(rec: dict, rerun: dict, ep, style: ThumbnailStyle) -> tuple[dict, dict[str, bytes]]:
    """The page entry of one episode and its thumbnails: (entry, JPEG file name -> bytes). The entry's views name
    their files as in the dict; :func:`write_entry` puts them in a folder. ``rerun`` is the episode's own record
    (the re-run's, or the record itself when drawn at run time)."""
    import io

    from activegrasp_env.observation import views_from_observation

    slug = file_stem(rec["method"])
    obs = ep.observation
    entry: dict = {"stamp": _stamp(rec), "views": [], "differences": compare(rec, rerun),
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
