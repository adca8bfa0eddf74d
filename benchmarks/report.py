"""Tables, plots and the leaderboard of benchmark results (``activegrasp bench report``).

    activegrasp bench report results/                      # every <protocol>.jsonl in results/
    activegrasp bench report results/ --out report/        # where the .md, .csv and .png files go
    activegrasp bench report a/ b/ --leaderboard LEADERBOARD.md
    activegrasp bench report results/paper100 --doc    # the tables into docs/results.md's marked block (RESULTS_DOC)
    activegrasp bench report results/occluded --table results/tables   # + offline SR and regret on the view table
    activegrasp bench report results/paper100 --html site/  # the results website instead (benchmarks.site)

Per method, the paper's Tab. 1 layout: Success, Drop, Fail, Invalid, SR (with its 95 % Wilson score interval)
and ECE (15 equal-width bins, over the executed grasps that carry a predicted success probability; Invalid
trials execute nothing and have none). Trials recorded as ``error`` are counted apart and left out of SR. Every
pair of methods is compared on the trials both ran (non-error): the exact McNemar test, i.e. a two-sided
binomial test of the discordant pairs (one method succeeds, the other does not) against 1/2. Outputs per
protocol: ``<protocol>.md``, ``<protocol>.csv`` (one row per method), ``<protocol>_pairs.csv``, and the plots
``<protocol>_sr.png`` (SR with intervals), ``<protocol>_reliability.png`` (a reliability diagram per method
with probabilities) and ``<protocol>_times.png`` (median seconds per trial by stage). ``--leaderboard`` merges
several result folders into one Markdown table; it refuses runs of different protocols (name or content
hash) or package versions, and a method present in two folders. ``--table`` appends, per method, its online SR
beside its offline SR and regret on the protocol's view-outcome table
(``benchmarks.view_table_scores.online_offline_markdown``).
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from collections import Counter
from pathlib import Path
from typing import Sequence

from . import records as records_io
from .plots import RELIABILITY_COLUMNS, plot_all  # noqa: F401  (the report's API since 0.1)
from .stats import (ALPHA, ECE_BINS, POWER, detectable_difference, expected_calibration_error,  # noqa: F401
                    mcnemar_exact, wilson)
from .summaries import (OUTCOMES, STAGES, MethodSummary, PairComparison, _stage_seconds, hosts_markdown,  # noqa: F401
                        latest, method_order, paired_comparisons, summarize)


class ReportError(ValueError):
    """Results that cannot be reported or merged together."""


# ------------------------------------------------------------------------------------------------------ loading
def read_jsonl(path: str | Path) -> list[dict]:
    """The records of one results file (:func:`benchmarks.records.read_jsonl`: a torn last line is left out)."""
    try:
        return records_io.read_jsonl(path)
    except records_io.RecordsError as e:
        raise ReportError(str(e)) from None


def result_files(path: str | Path) -> list[Path]:
    """``path`` itself if a file, else the ``*.jsonl`` results files of a folder (not the ``*.runs.jsonl`` logs)."""
    try:
        return records_io.results_files(path)
    except records_io.RecordsError as e:
        raise ReportError(str(e)) from None


def load(paths: Sequence[str | Path]) -> dict[str, list[dict]]:
    """protocol name -> its records (latest per key) over the given folders/files."""
    by_proto: dict[str, list[dict]] = {}
    for p in paths:
        for f in result_files(p):
            for i, r in enumerate(read_jsonl(f), 1):
                if str(r.get("selector", "")).startswith("table:"):
                    continue  # view-outcome tables are not methods (benchmarks.view_table)
                if not isinstance(r, dict) or "protocol" not in r or "method" not in r:
                    raise ReportError(f"{f}: record {i} is not a benchmark trial record (no 'protocol' or 'method' "
                                      "field); a results folder may hold only `activegrasp bench run` records: "
                                      "move other JSONL files out of it, or pass the results files themselves")
                by_proto.setdefault(r["protocol"], []).append(r)
    for proto, recs in by_proto.items():
        versions = sorted({(str(r.get("protocol_hash")), str(r.get("version"))) for r in recs})
        if len(versions) > 1:
            found = ", ".join(f"hash {h} (version {v}): {sum((str(r.get('protocol_hash')), str(r.get('version'))) == (h, v) for r in recs)} records"
                              for h, v in versions)
            raise ReportError(f"{proto}: the records hold {len(versions)} versions of the protocol ({found}); a report "
                              "compares trials of one version only. Report each version's records apart (their own "
                              "folders or files), or build the website (--html), which shows them side by side")
    return {k: latest(v) for k, v in by_proto.items()}


# ------------------------------------------------------------------------------------------------------ Markdown
def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.1f} %"


def _points(x: float, sign: bool = True) -> str:
    """A difference of rates in percentage points ("+4.0 pts")."""
    return "-" if not math.isfinite(x) else f"{100 * x:{'+' if sign else ''}.1f} pts"


def _num(x: float, fmt: str = ".3f") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def markdown_report(records: Sequence[dict], methods: Sequence[str] | None = None, title: bool = True) -> str:
    """The Markdown tables of one protocol's records: outcomes, SR and ECE; pairs; time per stage."""
    records = latest(records)
    if not records:
        return "(no records)\n"
    rows = summarize(records, methods)
    any_err = any(r.error for r in rows)
    head = records[0]
    lines = []
    if title:
        lines += [f"**{head['protocol']}** (protocol hash `{head.get('protocol_hash')}`, version {head.get('version')}, "
                  f"renderer {head.get('renderer')}, {head.get('protocol_trials')} trials per method)", ""]
    cols = ["Method", "Trials", "Success", "Drop", "Fail", "Invalid"] + (["Error"] if any_err else []) + \
           ["SR", "SR 95 % CI (Wilson)", "ECE", "ECE n"]
    lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for s in rows:
        done = f"{s.trials}" if s.protocol_trials in (None, s.trials) else f"{s.trials}/{s.protocol_trials}"
        cells = [s.method, done, s.success, s.drop, s.fail, s.invalid] + ([s.error] if any_err else []) + \
                [_pct(s.sr), f"{_pct(s.sr_low)} - {_pct(s.sr_high)}" if s.trials - s.error else "-", _num(s.ece), s.ece_n]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    reused = Counter(r["reused_from"]["protocol"] for r in records if r.get("reused_from"))
    if reused:
        lines += ["", "Records copied from identical trials of another protocol or results folder (`bench run --reuse`: "
                      "same env settings, scene, target and seed; runs are deterministic on one host): "
                  + ", ".join(f"{n} from `{p}`" for p, n in sorted(reused.items())) + "."]
    lines += ["", hosts_markdown(records).rstrip("\n")]
    if any_err:
        lines += ["", f"Error trials are left out of SR ({sum(r.error for r in rows)} in all; their tracebacks are in "
                      "the records; `activegrasp bench run ... --retry-errors` runs them again)."]
    pairs = paired_comparisons(records, methods)
    if pairs:
        lines += ["", "Paired comparison on the trials both methods ran (exact McNemar test on the discordant trials). "
                      f"*Detectable* is the smallest SR difference those trials detect with power {POWER:g} at "
                      f"alpha {ALPHA:g}, at the pair's observed discordance rate. A pair that is not significant and differs by less than "
                      "that is marked *underpowered*: the trials would often miss a true difference of that size, so "
                      "its tie is no evidence that the methods are equal:",
                  "", "| A | B | paired trials | only A succeeds | only B succeeds | both succeed | SR A - B | p "
                      "| detectable | |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        lines += [f"| {p.a} | {p.b} | {p.paired} | {p.only_a} | {p.only_b} | {p.both} | {_points(p.difference)} | "
                  f"{p.p_value:.3g} | {_points(p.detectable, sign=False)} | {'underpowered' if p.underpowered else ''} |"
                  for p in pairs]
        n_under = sum(p.underpowered for p in pairs)
        lines += ["", f"{n_under} of {len(pairs)} pair(s) are underpowered."]
    lines += ["", "Median seconds per trial, by stage (wall clock; the stages' medians need not add up to the total's):", "",
              "| Method | " + " | ".join(label for _, label in STAGES) + " | total |",
              "|---|" + "---|" * (len(STAGES) + 1)]
    for s in rows:
        lines.append(f"| {s.method} | " + " | ".join(_num(s.times[k], ".2f") for k, _ in STAGES)
                     + f" | {_num(s.times['total'], '.2f')} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------------- CSV
def write_csv(records: Sequence[dict], path: Path, pairs_path: Path, methods: Sequence[str] | None = None) -> None:
    rows = summarize(records, methods)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "trials", "success", "drop", "fail", "invalid", "error", "sr", "sr_ci_low", "sr_ci_high",
                    "ece", "ece_n", "mean_p_success", *[f"time_{k}_s" for k, _ in STAGES], "time_total_s"])
        for s in rows:
            w.writerow([s.method, s.trials, s.success, s.drop, s.fail, s.invalid, s.error, _csv(s.sr), _csv(s.sr_low),
                        _csv(s.sr_high), _csv(s.ece), s.ece_n, _csv(s.mean_p_success),
                        *[_csv(s.times[k]) for k, _ in STAGES], _csv(s.times["total"])])
    with open(pairs_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["a", "b", "paired", "only_a", "only_b", "both", "p_value", "sr_difference", "discordance",
                    "detectable_difference", "underpowered"])
        for p in paired_comparisons(records, methods):
            w.writerow([p.a, p.b, p.paired, p.only_a, p.only_b, p.both, _csv(p.p_value), _csv(p.difference),
                        _csv(p.discordance), _csv(p.detectable), int(p.underpowered)])


def _csv(x: float) -> str:
    return "" if x is None or not math.isfinite(x) else repr(float(x))


# -------------------------------------------------------------------------------------------------- leaderboard
def merge_for_leaderboard(folders: Sequence[str | Path]) -> tuple[list[dict], dict[str, str]]:
    """All records of several result folders, checked to be one protocol (name and hash) and one package
    version, each method from one folder only; returns (records, method -> folder)."""
    records, source = [], {}
    seen: dict[tuple, str] = {}
    for folder in folders:
        recs = [r for f in result_files(folder) for r in read_jsonl(f)]
        if not recs:
            raise ReportError(f"{folder}: no records")
        for r in recs:
            ident = (r.get("protocol"), r.get("protocol_hash"), r.get("version"))
            seen.setdefault(ident, str(folder))
        mine = {r["method"] for r in recs}
        for m in sorted(mine):
            if m in source:
                raise ReportError(f"method {m!r} is in both {source[m]} and {folder}: merge one run of each method")
            source[m] = str(folder)
        records += recs
    if len(seen) > 1:
        desc = "; ".join(f"{where}: protocol {p!r} (hash {h}), version {v}" for (p, h, v), where in seen.items())
        raise ReportError(f"refusing to merge runs of different protocols or package versions: {desc}")
    return latest(records), source


def leaderboard_markdown(records: Sequence[dict], source: dict[str, str]) -> str:
    rows = sorted(summarize(records), key=lambda s: (-(s.sr if math.isfinite(s.sr) else -1), s.method))
    head = records[0]
    lines = [f"# Leaderboard: {head['protocol']}", "",
             f"Protocol `{head['protocol']}` (hash `{head.get('protocol_hash')}`, {head.get('protocol_trials')} trials "
             f"per method), package version {head.get('version')}, renderer {head.get('renderer')}. Made by "
             "`activegrasp bench report ... --leaderboard`.", "",
             "| # | Method | Trials | Success | Drop | Fail | Invalid | SR | SR 95 % CI (Wilson) | ECE | results |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, s in enumerate(rows, 1):
        done = f"{s.trials}" if s.protocol_trials in (None, s.trials) else f"{s.trials}/{s.protocol_trials}"
        lines.append(f"| {i} | {s.method} | {done} | {s.success} | {s.drop} | {s.fail} | {s.invalid} | {_pct(s.sr)} | "
                     f"{_pct(s.sr_low)} - {_pct(s.sr_high)} | {_num(s.ece)} | `{source[s.method]}` |")
    lines += ["", hosts_markdown(records).rstrip("\n")]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------------- CLI
def sittings(paths: Sequence[str | Path], protocol: str) -> list[dict]:
    """The ``<protocol>.runs.jsonl`` lines (one per ``bench run`` sitting) next to the given results; each log once,
    however many of the given paths lie beside it (two results files of one folder share it)."""
    out, seen = [], set()
    for p in paths:
        p = Path(p)
        f = (p if p.is_dir() else p.parent) / f"{protocol}.runs.jsonl"
        if f.is_file() and f.resolve() not in seen:
            seen.add(f.resolve())
            out += [r for r in read_jsonl(f) if r.get("ran")]
    return out


def sittings_markdown(runs: Sequence[dict]) -> str:
    """How long each method took: its sittings' trials, wall time, workers and trials per hour."""
    if not runs:
        return ""
    lines = ["Wall time of the runs on this machine (`<protocol>.runs.jsonl`, one line per `activegrasp bench run` "
             "sitting; trials per hour = trials / wall time of the sitting):", "",
             "| Methods | trials run | wall time | workers | trials / hour | host, CPUs | finished |", "|---|---|---|---|---|---|---|"]
    for r in runs:
        note = " (killed; to its last trial)" if r.get("recovered") else " (interrupted)" if r.get("interrupted") else ""
        lines.append(f"| {', '.join(r['methods'])}{note} | {r['ran']} | {r['wall_s'] / 60:.1f} min | {r['workers']} | "
                     f"{r['trials_per_hour']:.0f} | {r.get('host', '?')}, {r.get('cpus', '?')}{_host_key(r)} | {r.get('finished_at', '?')} |")
    return "\n".join(lines) + "\n"


def _host_key(run: dict) -> str:
    facts = run.get("host_facts")
    return f" ({facts.get('cpu_model')}, `{facts.get('bits_key')}`)" if isinstance(facts, dict) else ""


README_MARK = "<!-- bench-report:{} -->", "<!-- /bench-report:{} -->"
"""Markers around the generated tables of a protocol in a Markdown file (``--doc``)."""
RESULTS_DOC = "docs/results.md"
"""The page whose marked blocks hold the committed result tables: where ``--doc`` without a path writes."""


def splice(path: str | Path, protocol: str, text: str, marks: tuple[str, str] = README_MARK) -> None:
    """Replace what lies between the protocol's markers (``marks``, formatted with its name) in a Markdown file
    with ``text``."""
    path = Path(path)
    doc = path.read_text(encoding="utf-8")
    start, end = (m.format(protocol) for m in marks)
    i, j = doc.find(start), doc.find(end)
    if i < 0 or j < i:
        raise ReportError(f"{path} has no '{start}' ... '{end}' block to put the {protocol} tables in; add the two "
                          "marker lines where they should go")
    path.write_text(doc[: i + len(start)] + "\n" + text.rstrip("\n") + "\n" + doc[j:], encoding="utf-8")


def write_report(records: Sequence[dict], out_dir: Path, stem: str, plots: bool = True, runs: Sequence[dict] = (),
                 extra: str = "") -> str:
    """Write ``<stem>.md`` (the tables, then ``extra`` Markdown, then the sittings), the CSVs and the plots."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md = markdown_report(records)
    if extra:
        md = md.rstrip("\n") + "\n\n" + extra
    if runs:
        md = md.rstrip("\n") + "\n\n" + sittings_markdown(runs)
    (out_dir / f"{stem}.md").write_text(md)
    write_csv(latest(records), out_dir / f"{stem}.csv", out_dir / f"{stem}_pairs.csv")
    if plots:
        plot_all(latest(records), out_dir, stem)
    return md


def default_report_dir(paths: list[str], protocol: str) -> Path:
    """Where a protocol's report goes without ``--out``: ``report/`` in the results folder that holds
    ``<protocol>.jsonl`` (or beside that file), else in the first folder given."""
    for p in map(Path, paths):
        if p.is_dir() and (p / f"{protocol}.jsonl").is_file():
            return p / "report"
        if p.is_file() and p.stem == protocol:
            return p.parent / "report"
    first = Path(paths[0])
    return (first if first.is_dir() else first.parent) / "report"


def main(argv: list[str] | None = None) -> int:
    """``activegrasp bench report``."""
    ap = argparse.ArgumentParser(prog="activegrasp bench report", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+", help="results folders (or .jsonl files)")
    ap.add_argument("--out", default=None, help="folder of the .md/.csv/.png files (default: the report/ folder beside "
                                                 "each protocol's records, e.g. results/occluded/report)")
    ap.add_argument("--leaderboard", default=None, help="merge the folders into this Markdown leaderboard file")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--doc", "--readme", dest="readme", metavar="PATH", nargs="?", const=RESULTS_DOC, default=None,
                    help=f"also put each protocol's tables into this Markdown file (no path: {RESULTS_DOC}), between "
                    "its '<!-- bench-report:PROTOCOL -->' and '<!-- /bench-report:PROTOCOL -->' lines")
    ap.add_argument("--table", metavar="PATH", nargs="+", default=None,
                    help="view-outcome tables folders ('bench table --out', e.g. results/tables) or table files: put "
                         "each method's offline SR and regret on its protocol's table of its own grasp policy beside "
                         "its online SR (several paths: tables of several grasp policies)")
    ap.add_argument("--html", metavar="DIR", default=None,
                    help="write the results website into DIR instead (index.html, plots/, thumbs/; opens from disk, "
                         "no network): leaderboard, pair matrix, plots and every trial (benchmarks.site)")
    ap.add_argument("--thumbnails", metavar="N", type=int, default=None,
                    help="with --html: re-run N trials per protocol version to draw each method's views: the first "
                         "trials where the methods disagree (default 0; a re-run costs what the trial cost to run; "
                         "drawings already in DIR/thumbs for the same records are always shown)")
    ap.add_argument("--trials", metavar="LIST", default=None,
                    help="with --html: re-run exactly these trials for thumbnails, e.g. '37' or '1,5,9' or '0-3'")
    ap.add_argument("--thumbnail-methods", metavar="METHOD", nargs="+", default=None,
                    help="with --html: re-run only these methods for thumbnails (default: all of them)")
    ap.add_argument("--workers", metavar="N", type=int, default=None,
                    help="with --html: re-run trials for thumbnails in N worker processes (default 1: in this process)")
    ap.add_argument("--no-progress", action="store_true", help="with --html: no progress bar while re-running trials")
    a = ap.parse_args(argv)
    if a.html is None and (a.thumbnails is not None or a.trials is not None or a.thumbnail_methods is not None
                           or a.workers is not None):
        ap.error("--thumbnails, --trials, --thumbnail-methods and --workers belong to --html DIR")
    if a.html is not None and (a.leaderboard or a.readme or a.table or a.out):
        ap.error("--html builds the website alone; run --out/--leaderboard/--doc/--table in another call")
    if a.html is not None:
        return _html_main(a)
    try:
        if a.leaderboard:
            records, source = merge_for_leaderboard(a.results)
            text = leaderboard_markdown(records, source)
            Path(a.leaderboard).parent.mkdir(parents=True, exist_ok=True)
            Path(a.leaderboard).write_text(text)
            print(text)
            print(f"wrote {a.leaderboard}")
            return 0
        outs = []
        for proto, recs in load(a.results).items():
            out = Path(a.out) if a.out else default_report_dir(a.results, proto)
            outs.append(out)
            extra = ""
            if a.table:
                from .view_table_scores import online_offline_markdown, table_for_report

                found = [f for f in (table_for_report(t, proto) for t in a.table) if f is not None]
                if not found:
                    print(f"activegrasp bench report: {' '.join(a.table)} has no view-outcome table of {proto!r}; its "
                          "report has no offline column", file=sys.stderr)
                else:
                    extra = online_offline_markdown(latest(recs), found)
            md = write_report(recs, out, proto, plots=not a.no_plots, runs=sittings(a.results, proto), extra=extra)
            print(md)
            if a.readme:
                splice(a.readme, proto, md)
                print(f"updated the {proto} block of {a.readme}")
        for out in dict.fromkeys(outs):
            print(f"wrote {out}/")
    except (ReportError, ValueError, FileNotFoundError) as e:
        print(f"activegrasp bench report: {e}", file=sys.stderr)
        return 2
    return 0


def _html_main(a) -> int:
    from .site import SiteConfig, SiteError, build_site
    from .site.data import parse_trials

    try:
        config = SiteConfig(out=Path(a.html), thumbnails=0 if a.thumbnails is None else a.thumbnails,
                            trials=parse_trials(a.trials) if a.trials is not None else None,
                            methods=a.thumbnail_methods, plots=not a.no_plots,
                            progress=not a.no_progress, workers=1 if a.workers is None else a.workers)
        result = build_site(a.results, config)
    except (SiteError, ReportError) as e:
        print(f"activegrasp bench report: {e}", file=sys.stderr)
        return 2
    for w in result.warnings:
        print(f"activegrasp bench report: warning: {w}", file=sys.stderr)
    print(f"wrote {result.index} ({result.bytes / 1e6:.1f} MB in {config.out}, {result.seconds:.1f} s); open it in a "
          "browser, no server needed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
