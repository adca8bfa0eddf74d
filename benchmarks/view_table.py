"""The view-outcome table of a protocol: for every trial, what one extra view at each of K candidates, and no
extra view, does to the grasp over R grasp seeds.

    activegrasp bench table --protocol paper100 --out results/tables              # K = 6, R = 2, ebm-v2-centred
    activegrasp bench table --protocol paper100 --candidates 16 --seeds 6 --grasp ebm --out results/tables

(the command line: :mod:`benchmarks.view_table_cli`)

A table trial resets the env once, snapshots the state after the initial views (:meth:`ActiveGraspEnv.snapshot`)
and restores it before every continuation: R grasps with no extra view, then for each of the K candidates one
view and R grasps from the state after it. The K candidates are spread evenly over the trial's reachable ones
(by their index on the candidate cap, which is ordered by elevation), so the subset is a function of the trial.
Grasp seed 0 is the trial's seed (the seed the benchmark runner gives the grasp policy); seed r > 0 is derived
from (trial seed, r).

It runs through the benchmark runner as the method ``table:KxR+<grasp policy>``: one record per trial in
``<out>/<protocol>.jsonl`` (resumable, ``--workers``, Ray, error records, sittings: as ``bench run``), whose
``table`` field holds the rows. Each (candidate, seed) cell restores the post-initial-view state, takes the view
and grasps (the view is retaken per seed, so no continuation starts from a restore after a view). :func:`load_table` reads them back into the arrays of
:mod:`benchmarks.view_table_stats`. The table's continuations all start from a restore, so their physics is not
bit for bit the runner's trial (docs/env.md, "Snapshots"): it samples the same outcome distribution. On a protocol with
``restore_after_reset = true`` (``oneview``) every reset ends with that restore, and each row (candidate, grasp
seed) is the runner's own continuation: seed 0 of candidate c is, bit for bit on the host, the trial a selector
that chose c would run (tested).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

TABLE_PREFIX = "table:"
DEFAULT_CANDIDATES = 6
DEFAULT_SEEDS = 2
_SPEC = re.compile(r"^table:(\d+)x(\d+)$")


@dataclass(frozen=True)
class TableSpec:
    """What a table trial measures."""

    candidates: int = DEFAULT_CANDIDATES
    """K: candidate views per trial, spread over the reachable ones (fewer when fewer are reachable)."""
    seeds: int = DEFAULT_SEEDS
    """R: grasp seeds per candidate and for the no-view row (>= 2, for the cross-fitted ceiling)."""

    def __post_init__(self):
        if not 1 <= self.candidates <= 1024:
            raise ValueError(f"candidates must be in [1, 1024], got {self.candidates}")
        if not 2 <= self.seeds <= 64:
            raise ValueError(f"seeds must be in [2, 64] (the ceiling is cross-fitted on two halves), got {self.seeds}")

    @property
    def selector(self) -> str:
        """The selector part of the method string, ``table:KxR``."""
        return f"{TABLE_PREFIX}{self.candidates}x{self.seeds}"


def parse_table_selector(selector: str) -> TableSpec | None:
    """``"table:8x4"`` -> TableSpec(8, 4); None for any other selector; ValueError for a malformed ``table:``."""
    if not selector.startswith(TABLE_PREFIX):
        return None
    m = _SPEC.match(selector)
    if m is None:
        raise ValueError(f"a view table is 'table:KxR' (K candidates, R grasp seeds, e.g. 'table:8x4'), got {selector!r}")
    return TableSpec(int(m.group(1)), int(m.group(2)))


def spread_subset(reachable: np.ndarray, k: int) -> list[int]:
    """K candidate indices spread evenly over the reachable ones (all of them when K >= their number)."""
    idx = np.flatnonzero(np.asarray(reachable))
    if len(idx) <= k:
        return idx.tolist()
    return idx[np.round(np.linspace(0, len(idx) - 1, k)).astype(int)].tolist()


def grasp_seed(trial_seed: int, r: int) -> int:
    """The grasp policy's seed for grasp seed ``r`` of a trial (``r = 0``: the trial's own seed)."""
    if r == 0:
        return int(trial_seed)
    return int(np.random.SeedSequence([int(trial_seed), int(r)]).generate_state(1)[0])


def run_table_trial(env, policy, spec: TableSpec, trial, scene, on_reset=None) -> dict[str, Any]:
    """One table trial on ``env`` (an ActiveGrasp env; its ``unwrapped`` is used) with grasp ``policy``.

    Returns the record's ``table`` field: ``candidates`` (env indices), ``no_view`` and ``views`` (one per
    candidate), each with per-seed ``outcomes``, ``reasons`` and ``p_success``; ``view_taken`` per candidate
    (a refused motion leaves the candidate's grasps on the post-initial-view state, recorded as such)."""
    from activegrasp_env.observation import views_from_observation

    u = env.unwrapped
    obs, info = u.reset(seed=trial.seed, options={"scene": scene, "target": trial.target})
    if on_reset is not None:
        on_reset(obs, info)
    start = u.snapshot()
    seeds = [grasp_seed(trial.seed, r) for r in range(spec.seeds)]

    def grasp(o: dict, seed: int, out: dict[str, list]) -> None:
        rows, prob = policy.predict(views_from_observation(o), max_grasps=u.max_grasps, seed=seed)
        rows = np.asarray(rows, dtype=np.float64)
        prob = np.asarray(prob, dtype=np.float64).reshape(-1)
        _, _, _, _, end = u.step((1, rows))
        k = int(end["executed_index"])
        out["outcomes"].append(end["outcome"])
        out["reasons"].append(end["outcome_reason"])
        out["p_success"].append(float(prob[k]) if 0 <= k < len(prob) and np.isfinite(prob[k]) else None)

    def row() -> dict[str, list]:
        return {"outcomes": [], "reasons": [], "p_success": []}

    candidates = spread_subset(obs["candidate_mask"], spec.candidates)
    no_view = row()
    for s in seeds:
        grasp(u.restore(start), s, no_view)
    table: dict[str, Any] = {"candidates": candidates, "grasp_seeds": seeds, "no_view": no_view, "views": []}
    for c in candidates:
        out = row()
        for i, s in enumerate(seeds):
            # restore, view, grasp for every seed (not one view and a snapshot after it): the continuation is then
            # the runner's own for that view and grasp seed, bit for bit where the protocol has restore_after_reset
            u.restore(start)
            o, _, _, _, step = u.step((0, int(c)))
            if i == 0:
                taken, rejected = bool(step.get("view_taken")), str(step.get("view_rejected", ""))
            grasp(o, s, out)
        table["views"].append({"candidate": int(c), "view_taken": taken, "view_rejected": rejected, **out})
    return table


def table_outcome_counts(table: dict) -> tuple[int, int]:
    """(successes, grasps) over a table record's rows, for the runner's progress bar."""
    rows = [table["no_view"], *table["views"]]
    outs = [o for r in rows for o in r["outcomes"]]
    return sum(o == "success" for o in outs), len(outs)


@dataclass
class LoadedTable:
    """A view-outcome table as arrays (the input of :mod:`benchmarks.view_table_stats`)."""

    protocol: str
    method: str
    outcomes: dict[int, np.ndarray]
    """trial -> (candidates, seeds) successes (1/0)."""
    no_view: dict[int, np.ndarray]
    """trial -> (seeds,) successes with no extra view."""
    candidates: dict[int, list[int]]
    """trial -> the env's candidate index of each row of ``outcomes``."""
    records: list[dict]


def _table_records(path: str | Path) -> list[dict]:
    from .records import latest_records, read_results

    return [r for r in latest_records(read_results(path)).values() if str(r.get("selector", "")).startswith(TABLE_PREFIX)]


def table_methods(path: str | Path) -> list[str]:
    """The tables a results file or folder holds, by method (``table:KxR+<grasp policy>``), sorted."""
    return sorted({r["method"] for r in _table_records(path)})


def load_table(path: str | Path, method: str | None = None) -> LoadedTable:
    """Read a table from a results file or folder (``bench table``'s ``--out``); error records are left out.
    ``method``: which table, when the file holds several (e.g. ``table:8x4+ebm-centred``)."""
    recs = _table_records(path)
    names = sorted({r["method"] for r in recs})
    if not names:
        raise ValueError(f"{path}: no view-table records (method 'table:KxR+<grasp policy>'); make them with "
                         "'activegrasp bench table'")
    if method is None:
        if len(names) > 1:
            raise ValueError(f"{path} holds several tables {names}: name one")
        method = names[0]
    if method not in names:
        raise ValueError(f"{path}: no table {method!r}; it holds {names}")
    out = LoadedTable(recs[0]["protocol"], method, {}, {}, {}, [])
    for r in sorted((r for r in recs if r["method"] == method), key=lambda r: int(r["trial"])):
        if r.get("outcome") == "error" or not r.get("table"):
            continue
        t, tab = int(r["trial"]), r["table"]
        out.outcomes[t] = np.array([[o == "success" for o in v["outcomes"]] for v in tab["views"]], dtype=np.float64)
        out.no_view[t] = np.array([o == "success" for o in tab["no_view"]["outcomes"]], dtype=np.float64)
        out.candidates[t] = [int(v["candidate"]) for v in tab["views"]]
        out.records.append(r)
    return out


def summary_markdown(table: LoadedTable) -> str:
    """The table's figures (:func:`benchmarks.view_table_stats.summarize`) as a Markdown table."""
    from .view_table_stats import summarize

    s = summarize(table.outcomes, table.no_view)
    k = [len(c) for c in table.candidates.values()]
    r = [len(v) for v in table.no_view.values()]
    rows = [("trials", f"{s.trials}"), ("candidates per trial (median)", f"{int(np.median(k))}"),
            ("grasp seeds", f"{min(r)}" if min(r) == max(r) else f"{min(r)}-{max(r)}"),
            ("no extra view: SR", f"{100 * s.no_view_sr:.1f} %"),
            ("one random table view: SR", f"{100 * s.random_view_sr:.1f} %"),
            ("ceiling (best view, cross-fitted): SR", f"{100 * s.ceiling_sr:.1f} %"),
            ("best fixed view position for every trial (cross-fitted): SR", f"{100 * s.fixed_position_sr:.1f} %"),
            ("naive ceiling (max of noisy rates, biased up)", f"{100 * s.naive_ceiling_sr:.1f} %"),
            ("floor (worst view, cross-fitted): SR", f"{100 * s.floor_sr:.1f} %"),
            ("headroom: ceiling - no view", f"{100 * s.headroom:+.1f} pts"),
            ("random view - no view", f"{100 * (s.random_view_sr - s.no_view_sr):+.1f} pts"),
            ("variance of P(success | view) across views", f"{s.view_spread:.3f}"),
            ("variance over grasp seeds (mean p(1 - p))", f"{s.seed_spread:.3f}")]
    head = f"**{table.protocol}**, `{table.method}`"
    return "\n".join([head, "", "| figure | value |", "|---|---|", *[f"| {a} | {b} |" for a, b in rows]]) + "\n"
