"""Tables and a figure from ``python -m experiments.drop_anatomy`` records.

    python -m experiments.drop_anatomy.report [RECORDS ...] [--png experiments/drop_anatomy/drop_classes.png]

Prints Markdown: outcomes, the drop classes (with a 95 % Wilson interval each), the same geometric rules applied
to the grasps that succeeded (how often a rule fires where nothing went wrong: its false-alarm rate), the
replays by outcome, and the geometry's medians for drops against successes.
"""
from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

from benchmarks.stats import wilson

from .geometry import ALONE_MAX_MOVE, CLASSES, GraspGeometry, classify

HERE = Path(__file__).resolve().parent
FEATURES = ("depth", "x_offset", "x_half", "y_span", "contact_angle", "pad_points", "neighbour_points")
REPLAYS = ("hand_clutter", "hand_alone", "hand_alone_70N")


def load(paths) -> list[dict]:
    recs = {}
    for p in paths:
        for line in Path(p).read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                recs[r["trial"]] = r
    return [recs[k] for k in sorted(recs)]


def geometry_of(r: dict) -> GraspGeometry:
    g = {k: (float("nan") if v is None else v) for k, v in r["geometry"].items()}
    return GraspGeometry(**g)


def geometric_class(r: dict) -> str:
    """The class the geometry alone gives (no replays): what the rules say of any executed grasp."""
    return classify(geometry_of(r), {})


def replay_outcome(r: dict, key: str) -> str:
    v = r["replays"][key]
    return v["outcome"] if key == "hand_clutter" or v["target_moved_m"] < ALONE_MAX_MOVE else "not comparable"


def auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """P(a drop's value > a success's value), ties counting half (the Mann-Whitney AUC); NaN values left out.
    0.5: the feature does not tell drops from successes; far from 0.5 in either direction: it does."""
    pos, neg = pos[np.isfinite(pos)], neg[np.isfinite(neg)]
    if not len(pos) or not len(neg):
        return float("nan")
    d = pos[:, None] - neg[None, :]
    return float(((d > 0).sum() + 0.5 * (d == 0).sum()) / d.size)


def markdown(recs: list[dict]) -> str:
    n = len(recs)
    out = Counter(r["outcome"] for r in recs)
    drops = [r for r in recs if r["outcome"] == "drop" and "geometry" in r]
    succ = [r for r in recs if r["outcome"] == "success" and "geometry" in r]
    lines = [f"{n} trials: " + ", ".join(f"{k} {out[k]}" for k in ("success", "drop", "fail", "invalid") if out[k]), ""]
    lines += ["| drop class | drops | share (95 % interval) | the geometric rule fires on successes |",
              "|---|---|---|---|"]
    cls = Counter(r["drop_class"] for r in drops)
    geo_succ = Counter(geometric_class(r) for r in succ)
    for c in CLASSES:
        lo, hi = wilson(cls[c], len(drops)) if drops else (float("nan"), float("nan"))
        fires = f"{geo_succ[c]} of {len(succ)}" if c in GEOMETRIC else "-"
        lines.append(f"| {c} | {cls[c]} | {cls[c] / max(len(drops), 1):.2f} ({lo:.2f}-{hi:.2f}) | {fires} |")
    lines += ["", "| replay of the same grasp | on drops: success / drop / fail / invalid / not comparable | "
              "on successes: the same |", "|---|---|---|"]
    for key in REPLAYS:
        cells = []
        for group in (drops, succ):
            c = Counter(replay_outcome(r, key) for r in group)
            cells.append(" / ".join(str(c[o]) for o in ("success", "drop", "fail", "invalid", "not comparable")))
        lines.append(f"| {key} | {cells[0]} | {cells[1]} |")
    lines += ["", "| drop class | drops | comparable alone | alone at 40 N: held | alone at 70 N: held |",
              "|---|---|---|---|---|"]
    for c in CLASSES:
        group = [r for r in drops if r["drop_class"] == c]
        if not group:
            continue
        comp = [r for r in group if replay_outcome(r, "hand_alone") != "not comparable"]
        held = [sum(replay_outcome(r, k) == "success" for r in comp) for k in ("hand_alone", "hand_alone_70N")]
        lines.append(f"| {c} | {len(group)} | {len(comp)} | {held[0]} | {held[1]} |")
    lines += ["", "| geometry (median) | drops | successes | AUC, drop against success |", "|---|---|---|---|"]
    for f in FEATURES:
        vals = [np.array([np.nan if r["geometry"][f] is None else r["geometry"][f] for r in g], float) for g in (drops, succ)]
        med = [np.nanmedian(v) if len(v) else np.nan for v in vals]
        lines.append(f"| {f} | {med[0]:.3f} | {med[1]:.3f} | {auc(*vals):.2f} |")
    mass = [np.array([np.nan if r.get("mass") is None else r["mass"] for r in g], float) for g in (drops, succ)]
    lines.append(f"| target mass (kg) | {np.nanmedian(mass[0]):.3f} | {np.nanmedian(mass[1]):.3f} | {auc(*mass):.2f} |")
    by_target = Counter(r["target"] for r in recs)
    drops_by = Counter(r["target"] for r in drops)
    lines += ["", "| target | trials | drops | drop rate |", "|---|---|---|---|"]
    for t, k in sorted(drops_by.items(), key=lambda kv: (-kv[1], kv[0])):
        lines.append(f"| {t} | {by_target[t]} | {k} | {k / by_target[t]:.2f} |")
    return "\n".join(lines) + "\n"


GEOMETRIC = CLASSES[:6]
"""The classes :func:`classify` gives from the geometry alone (the rest need the replays)."""


def figure(recs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drops = [r for r in recs if r["outcome"] == "drop" and "geometry" in r]
    succ = [r for r in recs if r["outcome"] == "success" and "geometry" in r]
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    cls = Counter(r["drop_class"] for r in drops)
    a.barh(list(CLASSES)[::-1], [cls[c] for c in CLASSES][::-1], color="tab:red")
    a.set_xlabel(f"drops (of {len(drops)})")
    a.set_title("why the benchmark's grasps drop")
    for group, colour, label in ((succ, "tab:green", "success"), (drops, "tab:red", "drop")):
        d = [100 * r["geometry"]["depth"] for r in group]
        ang = [np.nan if r["geometry"]["contact_angle"] is None else r["geometry"]["contact_angle"] for r in group]
        b.scatter(d, ang, s=14, c=colour, alpha=0.6, label=f"{label} ({len(group)})")
    b.axhline(np.degrees(np.arctan(0.9)), color="grey", lw=0.8, ls="--")
    b.axvline(1.0, color="grey", lw=0.8, ls=":")
    b.set_xlabel("depth of the target between the pads (cm)")
    b.set_ylabel("contact angle to the closing axis (deg)")
    b.set_title("every executed grasp: depth and contact angle")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def agreement(recs: list[dict], bench_path: Path, method: str) -> str:
    """How often the study's re-run trials end as the benchmark's own records of ``method`` did (same trial index:
    the same scene, target and seed), so that the drops studied are the benchmark's drops."""
    bench = {}
    for line in Path(bench_path).read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            if r.get("method") == method:
                bench[int(r["trial"])] = r
    both = [r for r in recs if r["trial"] in bench]
    same = sum(r["outcome"] == bench[r["trial"]]["outcome"] for r in both)
    views = sum(list(r.get("views") or []) == list(bench[r["trial"]].get("views") or []) for r in both)
    drops_here = sum(r["outcome"] == "drop" for r in both)
    drops_both = sum(r["outcome"] == "drop" == bench[r["trial"]]["outcome"] for r in both)
    return (f"Against `{bench_path}` ({method}, recorded on another host): {views} of {len(both)} trials take the "
            f"same views and {same} end with the same outcome; "
            f"{drops_both} of the {drops_here} drops here are drops there.\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="*", help="records (default: results/drops*.jsonl beside this script)")
    ap.add_argument("--png", default=str(HERE / "drop_classes.png"))
    ap.add_argument("--bench", default="results/paper400/paper400.jsonl",
                    help="the benchmark records to compare outcomes with ('' for none)")
    ap.add_argument("--method", default="random+ebm-centred", help="the method of --bench the study re-ran")
    a = ap.parse_args(argv)
    paths = a.records or sorted((HERE / "results").glob("drops*.jsonl"))
    if not paths:
        raise SystemExit("no records: run python -m experiments.drop_anatomy first")
    recs = load(paths)
    print(markdown(recs))
    if a.bench and Path(a.bench).exists():
        print(agreement(recs, Path(a.bench), a.method))
    figure(recs, Path(a.png))
    print(f"wrote {a.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
