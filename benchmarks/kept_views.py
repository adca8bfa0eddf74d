"""Views kept at run time (``activegrasp bench run --keep-views``): every trial's thumbnails, drawn by the worker
from the episode it just ran, so the results website shows every trial of every method without re-running any.

The worker draws what the site's re-renders draw (:func:`benchmarks.trial_drawing.draw_entry`: the colour and
depth of each view with the target outlined, the executed grasp in the last view, the candidate cap with the
selector's scores) and sends it with the record under :data:`KEPT_KEY`; the runner, the only writer, takes it out
of the record and saves it beside the results file, ``<protocol>.views/<trial>/<method>.json`` with its JPEGs,
before it appends the record. The records themselves are unchanged: a run with ``--keep-views`` writes the same
records as one without. ``bench report --html`` shows a kept drawing for the record it was drawn with (the same
stamp: method, trial, seed, outcome, views, protocol hash) and re-renders nothing for it.

Size: about 30 kB per (trial, method) on paper100 at the default style (4 views; measured in docs/benchmark.md).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

KEPT_KEY = "_kept_views"
"""The key under which a worker's record carries its drawing to the runner (never written to a results file)."""
HOST = "run"
"""The ``host`` of a kept drawing's page entry: drawn at run time from the recorded episode itself."""


def views_dir(results_file: str | os.PathLike) -> Path:
    """Where the kept views of a results file live: ``results/paper100.jsonl`` -> ``results/paper100.views/``."""
    return Path(results_file).with_suffix(".views")


def kept_payload(record: dict, episode, style=None) -> dict:
    """The drawing of a trial just run (``record`` and the :class:`~policies.episode.Episode` it came from):
    ``{"entry": page entry, "images": {file name: JPEG bytes}}``; a drawing that fails says why under ``error``
    (the record is never lost to it)."""
    from .trial_drawing import ThumbnailStyle, draw_entry

    try:
        entry, images = draw_entry(record, record, episode, style or ThumbnailStyle())
    except Exception as e:  # noqa: BLE001  (a drawing is optional; the trial's record is not)
        return {"error": f"{type(e).__name__}: {e}"}
    entry["host"] = HOST
    return {"entry": entry, "images": images}


def save_kept(results_file: str | os.PathLike, record: dict, payload: dict) -> Path | None:
    """Write a worker's drawing of ``record`` beside ``results_file``; returns the entry's path (None: the worker
    could not draw it). The JSON is written last, and by rename, so an entry on disk has all its images."""
    from .trial_drawing import file_stem

    if "entry" not in payload:
        return None
    folder = views_dir(results_file) / str(int(record["trial"]))
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in payload["images"].items():
        (folder / name).write_bytes(data)
    path = folder / f"{file_stem(record['method'])}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload["entry"]))
    os.replace(tmp, path)
    return path


def import_kept(group, out: Path) -> int:
    """Copy the kept drawings of ``group``'s records (from beside each of its results files) into the site folder
    ``out`` as the page's entries, ``thumbs/<group>/<trial>/``; returns how many. A drawing whose stamp does not
    match its record (the trial was run again since) or whose images are missing is left out."""
    from .trial_drawing import file_stem, stamp, write_entry

    by_key = {(r["method"], int(r["trial"])): r for r in group.records}
    root = out / "thumbs" / group.key
    n = 0
    for f in group.files:
        d = views_dir(f)
        if not d.is_dir():
            continue
        for (method, trial), rec in by_key.items():
            src = d / str(trial) / f"{file_stem(method)}.json"
            if not src.is_file():
                continue
            try:
                entry = json.loads(src.read_text())
            except ValueError:
                continue
            if entry.get("stamp") != stamp(rec):
                continue
            names = [v[k] for v in entry.get("views", []) for k in ("rgb", "depth")]
            if not all((src.parent / name).is_file() for name in names):
                continue
            images = {name: (src.parent / name).read_bytes() for name in names}
            page_entry = write_entry(entry, images, root / str(trial), out)
            (root / str(trial) / src.name).write_text(json.dumps(page_entry))
            n += 1
    return n
