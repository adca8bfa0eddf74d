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

import json
import sys
from pathlib import Path
from typing import Sequence

from ..trial_drawing import ThumbnailStyle, compare, file_stem, stamp, write_entry
from .data import Group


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
            entry.update(stamp=stamp(rec), differences=compare(rec, rerun),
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
        if rec is None or entry["stamp"] != stamp(rec) or f.parent.name != str(t) or f.stem != file_stem(m):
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
    from ..host import host_facts_for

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


