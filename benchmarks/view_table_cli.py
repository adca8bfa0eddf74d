"""``activegrasp bench table``: build (or resume) a protocol's view-outcome table and print its figures.

    activegrasp bench table --protocol paper100 --out results/tables              # K = 6, R = 2, ebm-v2-centred
    activegrasp bench table --protocol oneview --out results/tables --summary --score random fisherrf
    activegrasp bench table --protocol oneview --out results/tables --summary --doc     # into docs/results.md
    activegrasp bench table --protocol occluded --out results/tables/v2 --summary --doc --block occluded-v2

The table itself is :mod:`benchmarks.view_table`, its offline scores :mod:`benchmarks.view_table_scores`; this module is its command line (it runs the table through
:mod:`benchmarks.runner`, which :mod:`benchmarks.view_table` must not import).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import view_table, view_table_scores
from .methods import DEFAULT_GRASP_POLICY
from .protocol import load_protocol
from .report import RESULTS_DOC, ReportError, splice
from .runner import OrderlyStop, RunError, _count, run


def main(argv: list[str] | None = None) -> int:
    """``activegrasp bench table``: build (or resume) a protocol's view-outcome table, then print its figures."""
    ap = argparse.ArgumentParser(prog="activegrasp bench table", description=view_table.__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", required=True, help="a shipped protocol (quick, paper100, paper400) or a .toml path")
    ap.add_argument("--candidates", type=_count(1, "--candidates"), default=view_table.DEFAULT_CANDIDATES,
                    help="K candidate views per trial, spread over the reachable ones "
                         f"(default {view_table.DEFAULT_CANDIDATES})")
    ap.add_argument("--seeds", type=_count(2, "--seeds"), default=view_table.DEFAULT_SEEDS,
                    help=f"R grasp seeds per candidate and without a view (default {view_table.DEFAULT_SEEDS}; >= 2)")
    ap.add_argument("--grasp", default=None,
                    help=f"grasp policy (default {DEFAULT_GRASP_POLICY}; with --summary, the grasp policy of the one "
                         "KxR table in --out)")
    ap.add_argument("--out", default="results/tables", help="results folder (default: results/tables/)")
    ap.add_argument("--workers", type=_count(0, "--workers"), default=1, help="worker processes (default 1)")
    ap.add_argument("--threads", type=_count(1, "--threads"), default=1, help="torch threads per worker (default 1)")
    ap.add_argument("--limit", type=_count(0, "--limit"), default=None, help="at most this many trials in this sitting")
    ap.add_argument("--retry-errors", action="store_true", help="run again the trials recorded as errors")
    ap.add_argument("--summary", action="store_true", help="only print the figures of the table already in --out")
    ap.add_argument("--score", nargs="+", default=None, metavar="SELECTOR",
                    help="also score these view selectors offline on the table (registered names or import paths): "
                         "each chooses among the trial's table candidates (kept in <out>/<protocol>.choices.json, "
                         "resumable); prints expected SR and regret of every selector scored so far")
    ap.add_argument("--doc", metavar="PATH", nargs="?", const=RESULTS_DOC, default=None,
                    help=f"write the figures and scores into PATH's '<!-- bench-table:<protocol> -->' block "
                         f"(default {RESULTS_DOC})")
    ap.add_argument("--block", metavar="NAME", default=None,
                    help="with --doc: the block's name, '<!-- bench-table:NAME -->' (default: the protocol's name; "
                         "e.g. occluded-v2 for a second table of occluded, made with another grasp policy)")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    try:
        spec = view_table.TableSpec(a.candidates, a.seeds)
        method = f"{spec.selector}+{a.grasp or DEFAULT_GRASP_POLICY}"
        path = Path(a.out) / f"{load_protocol(a.protocol).name}.jsonl"
        if a.summary and a.grasp is None and path.exists():
            # a table made with another grasp policy (e.g. before the default moved to v2) is found by its shape
            same_shape = [m for m in view_table.table_methods(path) if m.startswith(f"{spec.selector}+")]
            if len(same_shape) > 1:
                raise ValueError(f"{path} holds {spec.selector} tables of several grasp policies {same_shape}: "
                                 "name one with --grasp")
            method = same_shape[0] if same_shape else method
        if not a.summary:
            with OrderlyStop("activegrasp bench table", a.out) as stop:
                s = run(a.protocol, [method], a.out, workers=a.workers, threads=a.threads, progress=not a.no_progress,
                        retry_errors=a.retry_errors, limit=a.limit)
            if stop.rc is not None:
                return stop.rc
            print(f"{s.path}: ran {s.ran} table trials in {s.wall_s:.1f} s wall ({s.workers} worker(s)); "
                  f"{s.skipped} were already done")
        table = view_table.load_table(path, method)
        print(view_table.summary_markdown(table))
        cpath = view_table_scores.choices_path(path)
        if a.score:
            view_table_scores.score_selectors(table, a.protocol, a.score, cpath, progress=not a.no_progress)
        choices = view_table_scores.read_choices(cpath, table)
        if choices:
            print(view_table_scores.scores_markdown(table, choices))
        if a.doc:
            block = a.block or table.protocol
            splice(a.doc, block, view_table_scores.table_doc_markdown(table, choices), marks=view_table_scores.TABLE_MARK)
            print(f"wrote the {table.protocol} table figures into {a.doc} (block {block!r})")
    except (RunError, ReportError, ValueError, FileNotFoundError) as e:
        print(f"activegrasp bench table: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
