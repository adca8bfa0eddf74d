"""Decision time of every view selector: the median time of one ``select`` over the 128 candidates, with its breakdown.

Run: ``python -m benchmarks.speed.views [--decisions 3] [--env ActiveGrasp-YCB-v0] [--seed 0] [--selectors a,b]``

A selector spec ``activegrasp=CHECKPOINT`` (or ``activegrasp-means=CHECKPOINT``) times the selector with another
grasp model, e.g. a candidate next model beside the shipped one in the same run
(``--selectors fisherrf,activegrasp,activegrasp=runs/v2s/valfit.pt``); the goals are checked on the plain names.

Every selector available by name is timed (``activegrasp`` too once its module exists; ``--selectors`` takes
names or import paths ``pkg.mod:Class``), each at its default settings, on the same observations: episodes of
the env (YCB objects: needs ``$ACTIVEGRASP_YCB_DIR``) are run until ``--decisions`` decisions were made; at
each decision every selector is asked in turn, on the observation with all 128 candidates offered (the
``candidate_mask`` set to 1 everywhere, so every selector scores every candidate), and the env then takes a
view drawn at random among the really available ones (seeded), so no selector steers what the others see.
Selectors are reset at the start of each episode. A decision's time is the wall time of ``select``; its
breakdown is the selector's ``last_timings`` (map update, grasp sampling, grad_eta, Fisher, gain, ... in that
order; any phase a selector reports is printed). The machine may be shared: the load average is printed.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

PHASE_ORDER = ("map_update", "grasp_sampling", "grad_eta", "fisher", "raycast", "gain")
"""Breakdown columns, in this order; phases a selector reports beyond these are appended."""
DEFAULT_ORDER = ("random", "fisherrf", "breyer", "activegrasp")


def default_selectors() -> list[str]:
    """The registered names whose module exists (so ``activegrasp`` joins once it is written), canonical order first."""
    from policies.views import available_selectors

    names = available_selectors(importable_only=True)
    return [n for n in DEFAULT_ORDER if n in names] + [n for n in names if n not in DEFAULT_ORDER]


CHECKPOINT_SELECTORS = ("activegrasp", "activegrasp-eq9", "activegrasp-means")
"""Selectors that take a grasp-model checkpoint in a ``NAME=CHECKPOINT`` spec."""


def build_selector(spec: str):
    """A selector from a name, an import path, or ``NAME=CHECKPOINT`` (NAME one of :data:`CHECKPOINT_SELECTORS`)."""
    from policies.views import make_selector

    if "=" not in spec:
        return make_selector(spec)
    name, ckpt = spec.split("=", 1)
    if name not in CHECKPOINT_SELECTORS:
        raise ValueError(f"selector spec {spec!r}: only {', '.join(CHECKPOINT_SELECTORS)} take '=CHECKPOINT' (a grasp "
                         f"model checkpoint), got {name!r}")
    if not os.path.isfile(ckpt):
        raise FileNotFoundError(f"selector spec {spec!r}: no checkpoint file {ckpt!r}")
    return make_selector(name, checkpoint=ckpt)


def time_decisions(selectors: dict, env_id: str, decisions: int, seed: int, env_kwargs: dict | None = None,
                   log=print) -> dict[str, list[dict]]:
    """Run episodes until ``decisions`` decisions; per selector, one record per decision: total seconds + phases."""
    import gymnasium as gym

    import activegrasp_env  # noqa: F401  (registers the env ids)

    env = gym.make(env_id, **(env_kwargs or {}))
    rng = np.random.default_rng(seed)
    records: dict[str, list[dict]] = {n: [] for n in selectors}
    done, episode = 0, 0
    try:
        while done < decisions:
            obs, info = env.reset(seed=seed + episode)
            log(f"episode {episode}: target {info['target_name']!r}, {int(obs['candidate_mask'].sum())} of "
                f"{len(obs['candidate_mask'])} candidates reachable ({os.getloadavg()[0]:.2f} load avg)")
            for sel in selectors.values():
                sel.reset(seed=seed + episode)
            while done < decisions and obs["views_left"] > 0 and obs["candidate_mask"].any():
                offered = dict(obs, candidate_mask=np.ones_like(obs["candidate_mask"]))
                line = []
                for name, sel in selectors.items():
                    t = time.perf_counter()
                    sel.select(offered)
                    dt = time.perf_counter() - t
                    records[name].append({"total": dt, **{k: float(v) for k, v in sel.last_timings.items()}})
                    line.append(f"{name} {dt:.2f} s")
                done += 1
                log(f"  decision {done}: " + ", ".join(line))
                idx = int(rng.choice(np.flatnonzero(obs["candidate_mask"])))
                obs, *_ = env.step((0, idx))
            episode += 1
    finally:
        env.close()
    return records


def phase_names(records: dict[str, list[dict]]) -> list[str]:
    """Every phase any selector reported, in ``PHASE_ORDER`` first."""
    seen = {k for recs in records.values() for r in recs for k in r if k != "total"}
    return [p for p in PHASE_ORDER if p in seen] + sorted(seen - set(PHASE_ORDER))


def format_table(records: dict[str, list[dict]], num_candidates: int = 128) -> str:
    """The results as a markdown table: median decision time (min-max) and the median of each phase."""
    phases = phase_names(records)
    head = ["selector", f"decision over {num_candidates} candidates: median (min-max)", *phases, "n"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, recs in records.items():
        if not recs:
            continue
        tot = [r["total"] for r in recs]
        cells = [name, f"**{statistics.median(tot):.3f} s** ({min(tot):.3f}-{max(tot):.3f})"]
        for p in phases:
            vals = [r[p] for r in recs if p in r]
            cells.append(f"{statistics.median(vals):.3f}" if vals else "-")
        cells.append(str(len(recs)))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def goals(records: dict[str, list[dict]]) -> list[str]:
    """The issue's goals, checked on these numbers."""
    med = {n: statistics.median(r["total"] for r in recs) for n, recs in records.items() if recs}
    out = []
    if "breyer" in med:
        out.append(f"breyer <= 1 s: {med['breyer']:.3f} s -> {'met' if med['breyer'] <= 1.0 else 'NOT met'}")
    if "activegrasp" in med:
        out.append(f"activegrasp <= 5 s: {med['activegrasp']:.3f} s -> {'met' if med['activegrasp'] <= 5.0 else 'NOT met'}")
        if "fisherrf" in med:  # a ratio, not a goal (the 1.5x goal was withdrawn in issue 30)
            out.append(f"activegrasp / fisherrf: {med['activegrasp'] / med['fisherrf']:.2f}x")
    return out


def main(argv: list[str] | None = None) -> None:
    """Time the selectors and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=3, help="decisions timed per selector (episodes run until then)")
    ap.add_argument("--env", default="ActiveGrasp-YCB-v0")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--selectors", default=None, help="comma-separated names, import paths or activegrasp=CHECKPOINT "
                    "(default: all available)")
    a = ap.parse_args(argv)
    names = a.selectors.split(",") if a.selectors else default_selectors()
    selectors = {}
    for n in names:
        t = time.perf_counter()
        try:
            selectors[n] = build_selector(n)
        except Exception as e:  # a selector that cannot be built is reported, the others are still timed
            print(f"{n}: skipped ({type(e).__name__}: {e})")
            continue
        print(f"{n}: constructed in {time.perf_counter() - t:.2f} s (not part of a decision)")
    if not selectors:
        raise SystemExit("no selector could be constructed")
    records = time_decisions(selectors, a.env, a.decisions, a.seed)
    print(f"\n{a.env}, {a.decisions} decisions, default settings, seconds; load average "
          f"{' / '.join(f'{x:.2f}' for x in os.getloadavg())} (1 / 5 / 15 min), {os.cpu_count()} CPUs\n")
    print(format_table(records))
    for g in goals(records):
        print(g)


if __name__ == "__main__":
    main()
