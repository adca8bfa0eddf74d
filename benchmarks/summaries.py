"""Per-method summaries and paired comparisons of benchmark records: the numbers every report shows.

:func:`summarize` gives one :class:`MethodSummary` per method (the paper's Tab. 1 counts, SR with its Wilson
interval, ECE, median seconds per stage); :func:`paired_comparisons` one :class:`PairComparison` per pair of
methods (exact McNemar on the trials both ran, the smallest detectable difference). The Markdown and CSV report
(:mod:`benchmarks.report`), its plots (:mod:`benchmarks.plots`) and the website (:mod:`benchmarks.site`) all
read them from here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from . import records as records_io
from .host import describe, record_bits_key
from .stats import ALPHA, POWER, detectable_difference, expected_calibration_error, mcnemar_exact, wilson

OUTCOMES = ("success", "drop", "fail", "invalid")
STAGES = (("reset", "reset"), ("select", "view selection"), ("view_step", "view motion"),
          ("grasp_decision", "grasp decision"), ("grasp_execution", "grasp execution"))
"""(timings key, label) of the stages of a trial, in order."""


def latest(records: Iterable[dict]) -> list[dict]:
    """One record per (method, trial): the last one (a retried error is superseded), in first-seen order."""
    return list(records_io.latest_records(records).values())


@dataclass
class MethodSummary:
    """One row of the table."""

    method: str
    trials: int
    """Records (errors included)."""
    success: int
    drop: int
    fail: int
    invalid: int
    error: int
    sr: float
    """success / (trials - error)."""
    sr_low: float
    sr_high: float
    ece: float
    """NaN when no executed grasp has a probability."""
    ece_n: int
    """Executed grasps with a probability."""
    mean_p_success: float
    protocol_trials: int | None
    times: dict
    """stage -> median seconds per trial (over non-error trials), plus ``total`` (the median trial's wall time). Medians,
    so that a sitting paused or slowed for a while (a suspended job, a busy machine) does not move the figure."""


def method_order(records: Iterable[dict], methods: Sequence[str] | None = None) -> list[str]:
    seen = list(dict.fromkeys(r["method"] for r in records))
    if methods:
        return [m for m in methods if m in seen] + [m for m in seen if m not in methods]
    return seen


def summarize(records: Sequence[dict], methods: Sequence[str] | None = None) -> list[MethodSummary]:
    """A :class:`MethodSummary` per method (in ``methods`` order, then first-seen)."""
    rows = []
    for m in method_order(records, methods):
        mine = [r for r in records if r["method"] == m]
        counts = {o: sum(r["outcome"] == o for r in mine) for o in (*OUTCOMES, "error")}
        ran = [r for r in mine if r["outcome"] != "error"]
        n = len(ran)
        lo, hi = wilson(counts["success"], n)
        conf = [(float(r["p_success"]), r["outcome"] == "success") for r in ran if r.get("p_success") is not None]
        e = expected_calibration_error([c for c, _ in conf], [s for _, s in conf]) if conf else float("nan")
        times = {}
        for key, _ in STAGES:
            vals = [_stage_seconds(r, key) for r in ran]
            times[key] = float(np.median(vals)) if vals else float("nan")
        walls = [float(r["wall_s"]) for r in ran if r.get("wall_s") is not None]
        times["total"] = float(np.median(walls)) if walls else float("nan")
        totals = {r.get("protocol_trials") for r in mine}
        rows.append(MethodSummary(m, len(mine), counts["success"], counts["drop"], counts["fail"], counts["invalid"],
                                  counts["error"], counts["success"] / n if n else float("nan"), lo, hi, e, len(conf),
                                  float(np.mean([c for c, _ in conf])) if conf else float("nan"),
                                  totals.pop() if len(totals) == 1 else None, times))
    return rows


def _stage_seconds(r: dict, key: str) -> float:
    v = (r.get("timings") or {}).get(key)
    if v is None:
        return 0.0
    return float(sum(v)) if isinstance(v, list) else float(v)


@dataclass
class PairComparison:
    a: str
    b: str
    paired: int
    """Trials both methods ran without error."""
    only_a: int
    only_b: int
    both: int
    p_value: float

    @property
    def discordance(self) -> float:
        """The share of paired trials where exactly one method succeeds."""
        return (self.only_a + self.only_b) / self.paired if self.paired else float("nan")

    @property
    def difference(self) -> float:
        """SR(a) - SR(b) on the paired trials."""
        return (self.only_a - self.only_b) / self.paired if self.paired else float("nan")

    @property
    def detectable(self) -> float:
        """The smallest SR difference these trials detect (exact McNemar, alpha = ``stats.ALPHA``, power
        ``stats.POWER``) at the observed discordance rate; ``nan`` when none can be."""
        if not self.paired or not (self.only_a + self.only_b):
            return float("nan")
        return detectable_difference(self.paired, self.discordance)

    @property
    def underpowered(self) -> bool:
        """Not significant at ``stats.ALPHA`` and the observed difference is below what the trials can detect
        (or none can be detected): a tie that is no evidence of equality."""
        mdd = self.detectable
        return self.p_value >= ALPHA and (not math.isfinite(mdd) or abs(self.difference) < mdd)


def paired_comparisons(records: Sequence[dict], methods: Sequence[str] | None = None) -> list[PairComparison]:
    """Exact McNemar between every pair of methods, on the trials both ran."""
    ok = {(r["method"], int(r["trial"])): r["outcome"] == "success" for r in records if r["outcome"] != "error"}
    order = method_order(records, methods)
    trials = sorted({t for _, t in ok})
    out = []
    for i, a in enumerate(order):
        for b in order[i + 1:]:
            common = [t for t in trials if (a, t) in ok and (b, t) in ok]
            only_a = sum(ok[(a, t)] and not ok[(b, t)] for t in common)
            only_b = sum(ok[(b, t)] and not ok[(a, t)] for t in common)
            both = sum(ok[(a, t)] and ok[(b, t)] for t in common)
            out.append(PairComparison(a, b, len(common), only_a, only_b, both, mcnemar_exact(only_a, only_b)))
    return out


def hosts_markdown(records: Sequence[dict]) -> str:
    """Which hosts produced the records (one line per bit-compatibility key, with its records and methods)."""
    groups: dict[str | None, list[dict]] = {}
    for r in records:
        groups.setdefault(record_bits_key(r), []).append(r)
    items = sorted(groups.items(), key=lambda kv: -len(kv[1]))
    lines = ["Hosts that produced these records (records are bitwise reproducible only on a host of the same key; "
             "docs/benchmark.md, \"Across hosts\"):", ""]
    for key, recs in items:
        methods = sorted({r["method"] for r in recs})
        lines.append(f"- {describe(recs[0].get('host_facts'))}: {len(recs)} record(s), "
                     f"{'all methods' if len(items) == 1 else ', '.join(methods)}")
    return "\n".join(lines) + "\n"
