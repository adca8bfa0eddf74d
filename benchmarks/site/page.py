"""Writing the site folder: ``index.html`` (style, script and data inline), ``plots/`` and ``thumbs/`` beside it."""
from __future__ import annotations

import html
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from ..kept_views import import_kept
from ..plots import plot_all
from ..trial_drawing import ThumbnailStyle
from .data import SiteError, group_data, load_groups, trials_to_render
from .thumbnails import render_group

STATIC = Path(__file__).resolve().parent / "static"
"""The page's template, style sheet and script (shipped as package data)."""
DATA_ID = "site-data"
"""The id of the ``<script type="application/json">`` element that holds the page's data."""


@dataclass
class SiteConfig:
    """What ``bench report --html`` builds."""

    out: Path
    """The site folder (created; ``index.html`` and the ``plots/`` and ``thumbs/`` folders are rewritten)."""
    thumbnails: int = 0
    """Trials to re-render per protocol version when ``trials`` is None: the first ones where the methods disagree
    (some succeed, some do not), then the first others. Re-rendering costs what the trials cost to run (about 7 min
    for one paper100 trial of 16 methods on 2 cores), so the default is none; drawings already in ``out/thumbs``
    for the same records are always shown."""
    trials: Sequence[int] | None = None
    """Re-render exactly these trial indices (of every protocol version that has them) instead."""
    methods: Sequence[str] | None = None
    """Re-render only these methods' runs (default: every method of the chosen trials); the page still lists
    every method's outcome."""
    plots: bool = True
    """Draw the SR and reliability plots (``benchmarks.plots.plot_all``)."""
    style: ThumbnailStyle = field(default_factory=ThumbnailStyle)
    progress: bool = True
    """A tqdm bar on stderr while trials are re-rendered."""
    workers: int = 1
    """Processes that re-render trials (1: in this process; each worker builds its own env and policies)."""

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if isinstance(self.thumbnails, bool) or not isinstance(self.thumbnails, int) or self.thumbnails < 0:
            raise SiteError(f"thumbnails must be an integer >= 0 (trials to re-render), got {self.thumbnails!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise SiteError(f"workers must be an integer >= 1 (processes that re-render trials), got {self.workers!r}")
        if self.out.exists() and not self.out.is_dir():
            raise SiteError(f"--html {self.out}: exists and is not a folder; give a folder for the site")


@dataclass
class SiteResult:
    index: Path
    seconds: float
    bytes: int
    """Size of the whole folder."""
    warnings: list[str]


def build_site(paths: Sequence[str | Path], config: SiteConfig) -> SiteResult:
    """Build the site of the results under ``paths`` (folders or ``.jsonl`` files) into ``config.out``."""
    t0 = time.perf_counter()
    groups, warnings = load_groups(paths)
    if config.methods is not None:
        known = sorted({m for g in groups for m in g.methods})
        unknown = [m for m in config.methods if m not in known]
        if unknown:
            raise SiteError(f"--thumbnail-methods {unknown} are not methods of these records; they have {known}")
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    pages = []
    for g in groups:
        data = group_data(g)
        if config.plots:
            for f in plot_all(g.records, out / "plots", g.key):
                kind = f.stem.rsplit("_", 1)[-1]
                data["plots"][kind] = f.relative_to(out).as_posix()
        chosen = trials_to_render(data, config.thumbnails, config.trials)
        if config.trials is not None and not chosen:
            data["notes"].append(f"none of the trials asked for ({', '.join(map(str, config.trials))}) is in these records")
        methods = None
        if config.methods is not None:
            methods = [m for m in config.methods if m in data["order"]]
        kept = import_kept(g, out)  # drawn at run time (bench run --keep-views): shown, never re-rendered
        if kept:
            data["notes"].append(f"{kept} of {len(g.records)} runs were drawn at run time (bench run --keep-views)")
        renders, notes = render_group(g, chosen, out, config.style, config.progress, methods, config.workers)
        data["renders"], data["notes"] = renders, data["notes"] + notes
        for n in notes:
            print(f"activegrasp bench report --html: {g.title}: {n}", file=sys.stderr)
        pages.append(data)
    site = {"groups": pages, "warnings": warnings, "generated": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "command": "activegrasp bench report " + " ".join(map(str, paths)) + f" --html {out}"}
    index = out / "index.html"
    index.write_text(render_index(site), encoding="utf-8")
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    return SiteResult(index, time.perf_counter() - t0, size, warnings)


def _script_json(obj) -> str:
    """JSON safe inside a ``<script>`` element: every ``<`` written ``\\u003c`` (so no ``</script>`` or ``<!--`` in
    the text can end or change the element; JSON.parse reads it back), no NaN."""
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).replace("<", "\\u003c")


def render_index(site: dict) -> str:
    """The page: the template with its style sheet, script and data put in."""
    page = (STATIC / "index.html").read_text(encoding="utf-8")
    titles = ", ".join(dict.fromkeys(g["protocol"] for g in site["groups"]))
    script = (STATIC / "site.js").read_text(encoding="utf-8")
    if "</" in script:  # it would end its <script> element early
        raise SiteError(f"{STATIC / 'site.js'} holds '</'; write '<\\/' instead")
    parts = {"{{DATA_ID}}": DATA_ID, "{{TITLE}}": html.escape(f"ActiveGrasp results: {titles}"),
             "{{CSS}}": (STATIC / "site.css").read_text(encoding="utf-8"), "{{JS}}": script,
             "{{DATA}}": _script_json(site)}  # last: the data may hold any text
    for k, v in parts.items():
        page = page.replace(k, v)
    return page
