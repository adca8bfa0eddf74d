"""Offline scores of view selectors on a view-outcome table: their choices, kept in a file, and the figures.

    activegrasp bench table --protocol oneview --out results/tables --score random fisherrf breyer activegrasp
    activegrasp bench table --protocol oneview --out results/tables --summary --doc     # into docs/results.md

A selector's offline choice for a table trial is what it picks from the observation the table trial started from
(the env's reset is deterministic on one host), with the candidate mask narrowed to the trial's table candidates.
Choosing is the slow part (a reset per trial, then each selector's decision: seconds for the Gaussian-map
selectors), so the choices are kept in ``<out>/<protocol>.choices.json`` beside the table, per selector and trial,
written after every trial: an interrupted scoring resumes, a selector added later is scored alone, and the
figures (:func:`scores_markdown`) and the docs block (``--doc``) are made from the file without the simulator.
The file records the table it belongs to and the bits key of the host that chose (a choice made elsewhere may
differ where the reset's bits do: docs/benchmark.md, "Across hosts").
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from policies.views.base import ViewSelector

from .view_table import TABLE_PREFIX, LoadedTable, load_table, summary_markdown

TABLE_MARK = "<!-- bench-table:{} -->", "<!-- /bench-table:{} -->"
"""Markers around a protocol's generated table figures in a Markdown file (``bench table --doc``)."""


def choices_path(table_file: str | Path) -> Path:
    """``<out>/<protocol>.jsonl`` -> ``<out>/<protocol>.choices.json``."""
    p = Path(table_file)
    return p.with_name(p.name[: -len(".jsonl")] + ".choices.json" if p.name.endswith(".jsonl") else p.name + ".choices.json")


def read_choices(path: str | Path, table: LoadedTable) -> dict[str, dict[int, int]]:
    """selector -> {trial: chosen candidate} from a choices file (empty if there is none). A file made for another
    table (method or protocol) is an error."""
    path = Path(path)
    if not path.exists():
        return {}
    data = json.loads(path.read_text(encoding="utf-8"))
    if (data.get("protocol"), data.get("table")) != (table.protocol, table.method):
        raise ValueError(f"{path} holds choices for {data.get('protocol')!r} table {data.get('table')!r}, not "
                         f"{table.protocol!r} table {table.method!r}: move it aside or point --out elsewhere")
    return {name: {int(t): int(c) for t, c in sel["trials"].items()} for name, sel in data["selectors"].items()}


def _write(path: Path, data: dict) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _merge(path: Path, header: dict, updates: dict[str, dict[str, tuple[int, float]]],
           models: dict[str, str] | None = None) -> None:
    """Add ``updates`` (selector -> {trial: (choice, seconds)}) to the choices file under an exclusive lock,
    re-reading it first: several scorers (e.g. a slow selector in one process, the fast ones in another) may
    write the same file without losing each other's choices. ``models``: selector -> SHA-256 of the grasp-model
    file it scored with (kept as the selector's ``model_sha256``)."""
    import fcntl

    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = json.loads(path.read_text(encoding="utf-8")) if path.exists() else dict(header, selectors={})
        if header["bits_key"] not in str(data.get("bits_key")).split("+"):
            data["bits_key"] = f"{data.get('bits_key')}+{header['bits_key']}"  # choices made on more than one host
        for name, trials in updates.items():
            entry = data["selectors"].setdefault(name, {"trials": {}, "select_s": {}})
            for t, (choice, seconds) in trials.items():
                entry["trials"][t] = choice
                entry.setdefault("select_s", {})[t] = seconds
            if (models or {}).get(name):
                entry["model_sha256"] = models[name]
        _write(path, data)


def table_observations(table: LoadedTable, protocol, trials: list[int] | None = None, env=None):
    """Yield ``(trial, observation)`` for the table's trials (or ``trials``): the observation the table trial started
    from (the env's reset is deterministic on one host), its candidate mask narrowed to the trial's table
    candidates. ``env``: an env of the protocol's settings (made here, and closed, if None)."""
    import gymnasium as gym

    import activegrasp_env  # noqa: F401  (registers the envs)
    from activegrasp_env.ids import env_id_for

    from .protocol import load_protocol, trial_list

    proto = load_protocol(protocol)
    if proto.name != table.protocol:
        raise ValueError(f"the table is of protocol {table.protocol!r}, not {proto.name!r}")
    by_index = {t.index: t for t in trial_list(proto)}
    own = env is None
    if own:
        kwargs = proto.env_kwargs()
        env = gym.make(env_id_for(kwargs.pop("object_set")), disable_env_checker=True, **kwargs)
    u = env.unwrapped
    try:
        for t in (sorted(table.outcomes) if trials is None else trials):
            trial = by_index[t]
            obs, _ = u.reset(seed=trial.seed, options={"scene": trial.scene_file, "target": trial.target})
            mask = np.zeros_like(obs["candidate_mask"])
            mask[table.candidates[t]] = obs["candidate_mask"][table.candidates[t]]
            yield trial, dict(obs, candidate_mask=mask)
    finally:
        if own:
            env.close()


def score_selectors(table: LoadedTable, protocol, names: list[str], path: str | Path, env=None,
                    progress: bool = False) -> dict[str, dict[int, int]]:
    """Choose, for every table trial a named selector has no choice for yet, and keep the choices in ``path``
    (after every trial). One reset per trial serves every selector. Returns every selector's choices in the file."""
    from tqdm import tqdm

    from policies.views.registry import make_selector

    from .host import host_facts

    path = Path(path)
    have = read_choices(path, table)
    header = {"protocol": table.protocol, "table": table.method, "bits_key": host_facts().get("bits_key")}
    selectors = {n: make_selector(n) for n in names}  # an unknown name fails before any work
    _share_grasp_model(table, selectors.values())
    todo = [t for t in sorted(table.outcomes) if any(t not in have.get(n, {}) for n in names)]
    if not todo:
        return read_choices(path, table)
    for trial, obs in tqdm(table_observations(table, protocol, todo, env), total=len(todo),
                           desc=f"offline choices ({', '.join(names)})", unit="trial", disable=not progress):
        t = trial.index
        updates = {}
        for name, sel in selectors.items():
            if t in have.get(name, {}):
                continue
            sel.reset(trial.seed)
            t0 = time.perf_counter()
            choice = int(sel.select(dict(obs, candidate_mask=obs["candidate_mask"].copy())))
            updates[name] = {str(t): (choice, round(time.perf_counter() - t0, 3))}
            have.setdefault(name, {})[t] = choice
        _merge(path, header, updates, {n: sel.model_sha256 for n, sel in selectors.items() if sel.model_sha256})
    return read_choices(path, table)


def _share_grasp_model(table: LoadedTable, selectors) -> None:
    """Give the selectors the table's grasp policy, as the benchmark's ``build`` does online: ActiveGrasp then scores
    with the model that grasped the table's rows (``ebm-v2-centred``'s v2, not its own default file), so its
    offline choice is the one ``activegrasp+<that policy>`` would make."""
    from policies.grasping.registry import make_grasp_policy

    grasp = table.method.split("+", 1)[1] if "+" in table.method else None
    policy = None
    for sel in selectors:
        if type(sel).use_grasp_policy is ViewSelector.use_grasp_policy:
            continue  # a selector without a grasp model: nothing to share (and no checkpoint to load)
        if policy is None and grasp is not None:
            policy = make_grasp_policy(grasp)
        if policy is not None:
            sel.use_grasp_policy(policy)


def offline_choices(table: LoadedTable, selector, protocol, env=None) -> dict[int, int]:
    """Each table trial's choice by one ``selector`` object (a :class:`~policies.views.base.ViewSelector`, e.g. a
    user's, unregistered), not kept in a file."""
    out = {}
    for trial, obs in table_observations(table, protocol, env=env):
        selector.reset(trial.seed)
        out[trial.index] = int(selector.select(obs))
    return out


def scores_markdown(table: LoadedTable, choices: dict[str, dict[int, int]]) -> str:
    """Expected SR and regret of every selector in ``choices`` on the trials it chose for, as a Markdown table
    (the random-view and ceiling rows on the whole table beside them)."""
    from .view_table_stats import offline_score, summarize

    s = summarize(table.outcomes, table.no_view)

    def row(name: str, trials: int, sr: float, low: float, high: float) -> str:
        return f"| {name} | {trials} | {100 * sr:.1f} % | {100 * (low - sr):.1f} pts | {100 * (high - sr):.1f} pts |"

    lines = ["| selector (offline, among the table's candidates) | trials | expected SR | regret | regret to the naive "
             "ceiling |", "|---|---|---|---|---|",
             row("no extra view", s.trials, s.no_view_sr, s.ceiling_sr, s.naive_ceiling_sr),
             row("a uniformly random table view", s.trials, s.random_view_sr, s.ceiling_sr, s.naive_ceiling_sr)]
    for name in sorted(choices):
        ch = {t: c for t, c in choices[name].items() if t in table.outcomes}
        if not ch:
            continue
        sc = offline_score({t: table.outcomes[t] for t in ch}, {t: table.candidates[t] for t in ch}, ch)
        naive = float(np.mean([table.outcomes[t].mean(axis=1).max() for t in ch]))
        lines.append(row(name, sc.trials, sc.sr, sc.ceiling_sr, naive))
    lines += [row("ceiling (cross-fitted)", s.trials, s.ceiling_sr, s.ceiling_sr, s.naive_ceiling_sr), "",
              "The regret is to the cross-fitted ceiling, a lower bound on the best view's SR (with 2 seeds it chooses "
              "on one grasp), so it can be negative; the naive ceiling is an upper bound. A selector's rows cover "
              "the trials it was scored on (its own ceilings)."]
    return "\n".join(lines) + "\n"


def table_doc_markdown(table: LoadedTable, choices: dict[str, dict[int, int]]) -> str:
    """The docs block of a table: its figures and, if any selector was scored, the offline scores."""
    text = summary_markdown(table)
    if choices:
        text += "\n" + scores_markdown(table, choices)
    return text


def online_offline_markdown(records: list[dict], table, choices: dict[str, dict[int, int]] | None = None) -> str:
    """Each benchmark method's online SR beside its selector's offline score on the protocol's view-outcome table
    (``bench report --table``): on the trials both cover, the online SR, the offline expected SR, the regret to the
    cross-fitted ceiling and the ceiling. ``table``: one :class:`LoadedTable` (with its ``choices``), or a list of
    ``(table, choices)`` pairs, tables of one protocol made with different grasp policies: each method is scored on
    the table of its own grasp policy. Offline figures need such a table and the selector's choices in its choices
    file; otherwise the row says which is missing."""
    from .view_table_stats import offline_score

    pairs = [(table, choices or {})] if isinstance(table, LoadedTable) else list(table)
    if not pairs:
        raise ValueError("online_offline_markdown needs at least one view-outcome table")
    by_grasp = {}
    for tab, ch in pairs:
        by_grasp.setdefault(tab.method.split("+", 1)[1] if "+" in tab.method else "", (tab, ch))
    by_method: dict[str, list[dict]] = {}
    for r in records:
        if r.get("outcome") != "error" and not str(r.get("selector", "")).startswith(TABLE_PREFIX):
            by_method.setdefault(r["method"], []).append(r)
    first = pairs[0][0]
    if len(pairs) == 1:
        head = (f"Online SR beside the offline score on the `{first.protocol}` view-outcome table (`{first.method}`, "
                f"{len(first.outcomes)} trials; ")
    else:
        head = (f"Online SR beside the offline score on the `{first.protocol}` view-outcome tables ("
                + "; ".join(f"`{t.method}`, {len(t.outcomes)} trials" for t, _ in pairs)
                + "; each method on the table of its own grasp policy; ")
    lines = [head + "[docs/benchmark.md](docs/benchmark.md#view-outcome-table-bench-table)). "
             "Offline, the selector chooses among the table's candidates from the same post-initial-view "
             "observation; online it chooses among all of them, and its SR is one grasp seed per trial:", "",
             "| method | online trials | online SR | trials in the table | online SR on them | offline SR | regret "
             "| ceiling (cross-fitted) |", "|---|---|---|---|---|---|---|---|"]
    for method, recs in by_method.items():
        sr = float(np.mean([r["outcome"] == "success" for r in recs]))
        sel, grasp = str(recs[0].get("selector", "")), str(recs[0].get("grasp_policy", ""))
        tab, chosen = by_grasp.get(grasp, pairs[0])
        mine = {int(r["trial"]): r for r in recs}
        both = sorted(set(mine) & set(tab.outcomes))
        cells = [method, str(len(recs)), f"{100 * sr:.1f} %", str(len(both))]
        if both:
            cells.append(f"{100 * np.mean([mine[t]['outcome'] == 'success' for t in both]):.1f} %")
        else:
            cells.append("-")
        ch = {t: chosen.get(sel, {})[t] for t in both if t in chosen.get(sel, {})}
        extra = _extra_views(method)
        if grasp not in by_grasp:
            have = ", ".join(f"`{g}`" for g in by_grasp)
            cells += [f"- (table{'s' if len(by_grasp) > 1 else ''} of {have}, not `{grasp}`)", "-", "-"]
        elif extra:
            cells += [f"- ({extra} more views than the protocol; the table scores one)", "-", "-"]
        elif not ch:
            cells += [f"- (not scored: `bench table --score {sel}`)" if sel else "-", "-", "-"]
        else:
            sc = offline_score({t: tab.outcomes[t] for t in ch}, {t: tab.candidates[t] for t in ch}, ch)
            note = "" if len(ch) == len(both) else f" ({len(ch)} trials)"
            cells += [f"{100 * sc.sr:.1f} %{note}", f"{100 * sc.regret:.1f} pts", f"{100 * sc.ceiling_sr:.1f} %"]
        lines.append("| " + " | ".join(cells) + " |")
    if not by_method:
        lines.append("| (no benchmark records) | | | | | | | |")
    return "\n".join(lines) + "\n"


def _extra_views(method: str) -> int:
    """Views a benchmark method takes beyond the protocol's (``random10``: 8), from its name alone; 0 for a name
    that does not parse or import here (a method recorded elsewhere or by an older version is still shown)."""
    from .methods import SELECTOR_ALIASES

    selector = method.split("+", 1)[0].strip()
    return int(SELECTOR_ALIASES[selector][1]) if selector in SELECTOR_ALIASES else 0


def table_for_report(path: str | Path, protocol: str) -> tuple[LoadedTable, dict[str, dict[int, int]]] | None:
    """The view-outcome table of ``protocol`` and its offline choices for ``bench report --table PATH``: PATH is a
    tables folder (``<PATH>/<protocol>.jsonl``) or one table file; None when it holds no table of that protocol (an
    empty file too: a table build stopped before its first trial)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"--table {path}: no such file or folder (a 'bench table --out' folder or its .jsonl)")
    file = path / f"{protocol}.jsonl" if path.is_dir() else path
    if not file.is_file() or not file.read_text().strip():
        return None  # no table, or one whose first sitting stopped before its first trial
    table = load_table(file)
    if table.protocol != protocol:
        return None
    return table, read_choices(choices_path(file), table)
