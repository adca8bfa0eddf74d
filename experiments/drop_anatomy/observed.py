"""Can the views see what drops a grasp? The study's geometry again, on the points the policy observed.

    python -m experiments.drop_anatomy.observed [--shard K/N] [--out experiments/drop_anatomy/results/observed.jsonl]
    python -m experiments.drop_anatomy.observed --report      # the AUCs against the true-surface figures

For every executed grasp of the drop-anatomy records (``results/drops.*.jsonl``), the trial is played again up to
the grasp decision (same protocol, scene, target and seed, so the same views), and :func:`geometry.measure` is run
on the **observed** target points of those views (voxel means at 3 mm, normals by PCA of 16 neighbours, turned
toward the cameras) instead of the true surface. If the observed contact angle and depth separate drops from
successes as the true ones do (AUC 0.81 and 0.26), an observation-only check can demote such grasps before they are
executed; if not, the model has to learn it from labels. Resumable: one JSON line per trial.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .geometry import FRICTION, measure
from .report import auc, load

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "observed.jsonl"
VOXEL = 0.003
"""Voxel (m) of the observed target points' means before the normals are estimated."""
NEIGHBOURS = 16
"""Neighbours of each point in the PCA of its normal."""


class _Decision(Exception):
    """Raised by :class:`CaptureViews` to end the episode at the grasp decision."""


class CaptureViews:
    """A grasp policy stand-in that keeps the views the episode hands to the grasp decision and stops there."""

    def __init__(self):
        self.views = None

    def predict(self, views, max_grasps: int = 16, seed: int | None = None):
        self.views = list(views)
        raise _Decision


def observed_geometry(views, row: np.ndarray) -> dict:
    from policies.grasping.contact import ContactCheckConfig, observed_surface

    pts, normals = observed_surface(views, ContactCheckConfig(voxel=VOXEL, neighbours=NEIGHBOURS))
    geo = measure(row, (pts, normals), np.zeros((0, 3)))
    return {"target_points": int(len(pts)), **{k: geo.to_dict()[k] for k in ("contact_angle", "depth", "pad_points")}}


def run(a) -> int:
    import gymnasium as gym
    import torch

    torch.set_num_threads(1)
    import activegrasp_env  # noqa: F401  (registers the envs)
    from activegrasp_env.ids import env_id_for
    from benchmarks.methods import build, parse_method
    from benchmarks.protocol import load_protocol, trial_list
    from policies.episode import Episode, play_episode

    shard, shards = (int(v) for v in a.shard.split("/"))
    recs = [r for r in load(sorted((HERE / "results").glob("drops*.jsonl"))) if "grasp" in r]
    proto = load_protocol(a.protocol)
    trials = {t.index: t for t in trial_list(proto)}
    method = parse_method(a.method)
    out = Path(a.out)
    seen = {json.loads(l)["trial"] for l in out.read_text().splitlines() if l.strip()} if out.exists() else set()
    kwargs = proto.env_kwargs(view_budget=method.view_budget(proto.view_budget))
    env = gym.make(env_id_for(kwargs.pop("object_set")), max_episode_steps=max(129, kwargs["view_budget"] + 1),
                   disable_env_checker=True, **kwargs)
    selector, _ = build(method)
    with out.open("a") as f:
        for r in recs:
            if r["trial"] in seen or r["trial"] % shards != shard:
                continue
            t, cap, ep = trials[r["trial"]], CaptureViews(), Episode()
            try:
                play_episode(env, selector, cap, seed=t.seed, options={"scene": t.scene_file, "target": t.target},
                             episode=ep)
            except _Decision:
                pass
            rec = {"trial": r["trial"], "outcome": r["outcome"],
                   "same_views": [int(v) for v in ep.chosen_views] == list(r["views"]),
                   "true_contact_angle": r["geometry"]["contact_angle"], "true_depth": r["geometry"]["depth"],
                   **observed_geometry(cap.views, np.asarray(r["grasp"]))}
            f.write(json.dumps(rec) + "\n")
            f.flush()
            print(f"trial {r['trial']}: {r['outcome']:8s} true {rec['true_contact_angle']} observed "
                  f"{rec.get('contact_angle')}", file=sys.stderr, flush=True)
    env.close()
    return 0


def report(paths) -> str:
    rows = [json.loads(l) for p in paths for l in Path(p).read_text().splitlines() if l.strip()]
    rows = list({r["trial"]: r for r in rows}.values())
    drop = [r for r in rows if r["outcome"] == "drop"]
    succ = [r for r in rows if r["outcome"] == "success"]

    def col(group, key):
        return np.array([np.nan if r.get(key) is None else r[key] for r in group], float)

    cone = np.degrees(np.arctan(FRICTION))
    lines = [f"{len(rows)} executed grasps ({len(drop)} drops, {len(succ)} successes)", "",
             "| feature | true surface: AUC drop against success | observed points: AUC | observed: median drop / success "
             "| Spearman true vs observed (all) |", "|---|---|---|---|---|"]
    from scipy.stats import spearmanr

    for true_key, key in (("true_contact_angle", "contact_angle"), ("true_depth", "depth")):
        t_all, o_all = col(rows, true_key), col(rows, key)
        ok = np.isfinite(t_all) & np.isfinite(o_all)
        rho = spearmanr(t_all[ok], o_all[ok]).statistic if ok.sum() > 2 else float("nan")
        lines.append(f"| {key} | {auc(col(drop, true_key), col(succ, true_key)):.2f} | "
                     f"{auc(col(drop, key), col(succ, key)):.2f} | {np.nanmedian(col(drop, key)):.3f} / "
                     f"{np.nanmedian(col(succ, key)):.3f} | {rho:.2f} |")
    fires = [int(np.sum(col(g, "contact_angle") > cone)) for g in (drop, succ)]
    missing = [int(np.sum(~np.isfinite(col(g, "contact_angle")))) for g in (drop, succ)]
    lines += ["", f"The rule 'observed contact angle > {cone:.0f} degrees' fires on {fires[0]} of {len(drop)} drops and "
              f"{fires[1]} of {len(succ)} successes (no angle, too few observed points between the pads: "
              f"{missing[0]} drops, {missing[1]} successes)."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default="paper400")
    ap.add_argument("--method", default="random+ebm-centred")
    ap.add_argument("--shard", default="0/1", metavar="K/N")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--report", action="store_true", help="print the AUCs of the records in --out (and shards)")
    a = ap.parse_args(argv)
    if a.report:
        paths = sorted(Path(a.out).parent.glob(Path(a.out).stem + "*.jsonl"))
        if not paths:
            raise SystemExit(f"no records like {a.out}: run python -m experiments.drop_anatomy.observed first")
        print(report(paths))
        return 0
    return run(a)


if __name__ == "__main__":
    raise SystemExit(main())
