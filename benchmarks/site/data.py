"""Records -> the data the results page shows (plain JSON-safe dicts; the page's script draws them).

Records are grouped by **protocol version**: (protocol name, protocol hash, package version). Two groups of the
same protocol name are two sections of the page, never one table: their trials differ (a changed scene, target
or setting changes the hash) or the code that ran them does. The statistics are those of the report
(:func:`benchmarks.summaries.summarize`, :func:`benchmarks.summaries.paired_comparisons`); nothing is recomputed
here.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from .. import records as records_io
from .. import summaries
from ..host import describe, record_bits_key
from ..stats import ALPHA, POWER
from ..trial_drawing import slug


class SiteError(ValueError):
    """Results the site cannot be built from: the message says what was wrong and what is allowed."""


@dataclass
class Group:
    """The records of one protocol version."""

    protocol: str
    protocol_hash: str | None
    version: str | None
    records: list[dict]
    """Latest record per (method, trial) (:func:`benchmarks.summaries.latest`)."""
    files: list[str] = field(default_factory=list)

    @property
    def methods(self) -> list[str]:
        return list(dict.fromkeys(r["method"] for r in self.records))

    @property
    def key(self) -> str:
        """A file-name-safe identifier: ``<protocol>-<hash>-<version>``."""
        return slug(f"{self.protocol}-{self.protocol_hash}-{self.version}")

    @property
    def title(self) -> str:
        return f"{self.protocol} (protocol hash {self.protocol_hash}, version {self.version})"


def load_groups(paths: Sequence[str | Path]) -> tuple[list[Group], list[str]]:
    """(groups, warnings) of the results files under ``paths`` (folders or ``.jsonl`` files). Warnings: a torn last
    line left out, records of one protocol name under several versions. SiteError: no results file, a file with
    no records, a line that is not a trial record."""
    if not paths:
        raise SiteError("no results given: pass results folders (the --out of `activegrasp bench run`) or .jsonl files")
    groups: dict[tuple, Group] = {}
    warnings: list[str] = []
    for p in paths:
        try:
            files = records_io.results_files(p)
        except records_io.RecordsError as e:
            raise SiteError(str(e)) from None
        for f in files:
            try:
                recs, torn = records_io.read_jsonl_with_torn(f)
            except records_io.RecordsError as e:
                raise SiteError(str(e)) from None
            if torn:
                warnings.append(f"{f}: its last line ({torn} bytes) has no newline: a run was killed while writing "
                                "it; that trial is left out (a resumed `bench run` runs it again)")
            if not recs:
                raise SiteError(f"{f}: no records (an empty results file); a results file holds one JSON record per "
                                "line, written by `activegrasp bench run`")
            for i, r in enumerate(recs, 1):
                if str(r.get("selector", "")).startswith("table:"):
                    continue  # view-outcome tables are not methods
                missing = [k for k in ("protocol", "method", "trial", "outcome") if k not in r]
                if missing:
                    raise SiteError(f"{f}: record {i} is not a benchmark trial record (no {missing} field); a results "
                                    "folder may hold only `activegrasp bench run` records: move other JSONL files "
                                    "out of it, or pass the results files themselves")
                ident = (r["protocol"], r.get("protocol_hash"), r.get("version"))
                g = groups.setdefault(ident, Group(*ident, records=[]))
                g.records.append(r)
                if str(f) not in g.files:
                    g.files.append(str(f))
    if not groups:
        raise SiteError(f"no trial records in {[str(p) for p in paths]} (only view-outcome tables); the site needs "
                        "`activegrasp bench run` results")
    out = list(groups.values())
    for g in out:
        g.records = summaries.latest(g.records)
    names: dict[str, list[Group]] = {}
    for g in out:
        names.setdefault(g.protocol, []).append(g)
    for name, gs in names.items():
        if len(gs) > 1:
            warnings.append(f"protocol {name!r} has records of {len(gs)} versions ("
                            + "; ".join(f"hash {g.protocol_hash}, version {g.version}: {len(g.records)} records"
                                        for g in gs)
                            + "); they are shown apart, never merged (their trials or code differ)")
    return out, warnings


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


def _host_short(records: list[dict]) -> str:
    """``AMD EPYC [a46277d0be67]``, ``unrecorded`` or ``3 hosts``: the leaderboard's cell (the full line is its tooltip)."""
    keys = {record_bits_key(r) for r in records}
    if len(keys) > 1:
        return f"{len(keys)} hosts"
    facts = records[0].get("host_facts")
    return f"{facts.get('cpu_model')} [{next(iter(keys))}]" if facts else "unrecorded"


def _host_of(records: list[dict]) -> str:
    keys = {record_bits_key(r) for r in records}
    if len(keys) > 1:
        return f"{len(keys)} hosts: " + "; ".join(sorted(describe(next(r.get("host_facts") for r in records
                                                                         if record_bits_key(r) == k)) for k in keys))
    return describe(records[0].get("host_facts"))


def group_data(g: Group) -> dict:
    """The page's data of one group: leaderboard rows, pairs and the trials (without renders or plots)."""
    recs = g.records
    rows = summaries.summarize(recs)
    head = recs[0]
    methods = []
    for s in rows:
        mine = [r for r in recs if r["method"] == s.method]
        methods.append({
            "method": s.method, "trials": s.trials, "protocol_trials": s.protocol_trials, "success": s.success,
            "drop": s.drop, "fail": s.fail, "invalid": s.invalid, "error": s.error, "sr": _num(s.sr),
            "sr_low": _num(s.sr_low), "sr_high": _num(s.sr_high), "ece": _num(s.ece), "ece_n": s.ece_n,
            "seconds": _num(s.times["total"]), "host": _host_of(mine), "host_short": _host_short(mine),
        })
    pairs = [{"a": p.a, "b": p.b, "paired": p.paired, "only_a": p.only_a, "only_b": p.only_b, "both": p.both,
              "p": _num(p.p_value), "diff": _num(p.difference), "detectable": _num(p.detectable),
              "underpowered": bool(p.underpowered)} for p in summaries.paired_comparisons(recs)]
    order = [s.method for s in rows]
    by_trial: dict[int, dict] = {}
    for r in recs:
        t = int(r["trial"])
        row = by_trial.setdefault(t, {"trial": t, "scene": r.get("scene"), "target_name": r.get("target_name"),
                                      "seed": r.get("seed"), "runs": {}})
        row["runs"][r["method"]] = {"outcome": r["outcome"], "reason": r.get("reason") or "",
                                    "p": _num(r.get("p_success")), "views": list(r.get("views") or []),
                                    "executed": r.get("executed_index", -1)}
    trials = [by_trial[t] for t in sorted(by_trial)]
    for row in trials:
        row["disagree"] = disagree(row["runs"])
    return {
        "key": g.key, "title": g.title, "protocol": g.protocol, "protocol_hash": g.protocol_hash, "version": g.version,
        "renderer": head.get("renderer"), "protocol_trials": head.get("protocol_trials"), "files": g.files,
        "hosts": summaries.hosts_markdown(recs).splitlines()[2:], "methods": methods, "order": order, "pairs": pairs,
        "alpha": ALPHA, "power": POWER, "trials": trials, "plots": {}, "renders": {}, "notes": [],
    }


def disagree(runs: dict[str, dict]) -> bool:
    """Whether the methods of a trial disagree: some succeed and some do not (error trials left out)."""
    ok = {run["outcome"] == "success" for run in runs.values() if run["outcome"] != "error"}
    return len(ok) > 1


def parse_trials(text: str) -> list[int]:
    """``"1,5,9"`` or ``"0-3,7"`` -> sorted trial indices; SiteError naming the bad part."""
    out: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise SiteError(f"--trials {text!r}: {part!r} is not a trial index or range; use e.g. '37' or '1,5,9' or "
                            "'0-3,7' (trial indices of the protocol, from 0)")
        lo, hi = int(m[1]), int(m[2] or m[1])
        if hi < lo:
            raise SiteError(f"--trials {text!r}: the range {part!r} runs backwards")
        out.update(range(lo, hi + 1))
    return sorted(out)


def trials_to_render(data: dict, count: int, chosen: Sequence[int] | None) -> list[int]:
    """The trials to re-render: ``chosen`` (those the group has), else the first ``count`` trials where the methods
    disagree, then the first others."""
    have = [row["trial"] for row in data["trials"]]
    if chosen is not None:
        return [t for t in chosen if t in set(have)]
    split = [row["trial"] for row in data["trials"] if row["disagree"]]
    rest = [t for t in have if t not in set(split)]
    return (split + rest)[: max(0, count)]
