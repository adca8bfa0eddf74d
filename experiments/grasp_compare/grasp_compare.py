"""Grasp policies side by side in the YCB env, on the same trials (``python -m experiments.grasp_compare``).

Each trial is a reset of ``ActiveGrasp-YCB-v0`` (the 2 fixed initial views, no active view) followed by one
grasp action; every policy gets the same trial (same scene, same seed, same views) and the env executes its
ranked rows with the Franka arm. Two settings:

* **isolated**: one YCB object alone on the table (each object of the set in turn, a seeded yaw);
* **clutter**: the env's seeded 10-object YCB scenes.

It prints, per setting and policy, Success / Drop / Fail / Invalid, SR with its 95 % Wilson interval, the
trials where one policy succeeds and the other does not, and, for policies with probabilities (``ebm``),
**ECE(Bullet)**: the predicted p_S of each executed row against its outcome (15 equal-width bins; Invalid
trials, where no row was executed, have no confidence to judge), next to **ECE if calibrated**: the median
(95th percentile) ECE a perfectly calibrated model would show at the same confidences and sample size
(``calibration.ece_floor``; at ~100 grasps it is near 0.08, so smaller differences are noise). ``--out`` writes every trial as JSONL.

    python -m experiments.grasp_compare --isolated 30 --clutter 40 --policies ebm antipodal
    python -m experiments.grasp_compare --policies ebm antipodal --rescore uncalibrated=assets/models/ebm_uncalibrated.pt

``--rescore`` scores every grasp an EBM policy executed with other models as well (e.g. the same network without
its temperature fit), so their calibration is compared on exactly the same executed grasps.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks.records import read_jsonl
from benchmarks.stats import wilson
from policies.grasping.centring import CentringConfig
from policies.grasping.ebm.policy import model_points

OUTCOMES = ("success", "drop", "fail", "invalid")


def parse_schedule(text: str):
    """``"12x2+4"`` -> SamplerConfig(levels=12, steps_per_level=2, refine_steps=4) (the other fields default)."""
    from policies.grasping.ebm.sampler import SamplerConfig

    import re

    m = re.fullmatch(r"\s*(\d+)\s*x\s*(\d+)\s*\+\s*(\d+)\s*", text)
    if not m or int(m[1]) < 1 or int(m[2]) < 1:
        raise ValueError(f"sampler schedule {text!r}: expected LEVELSxSTEPS+REFINE with LEVELS, STEPS >= 1, e.g. 12x2+4")
    return SamplerConfig(levels=int(m[1]), steps_per_level=int(m[2]), refine_steps=int(m[3]))


CENTRING_OPTIONS = {"centre": CentringConfig(), "centre-keep": CentringConfig(demote_collisions=False),
                    "centre-xy": CentringConfig(axes=(0, 1), demote_collisions=False)}
"""``,OPTION`` of an EBM policy spec: centre the sampled grasps along x (across the fingers; the defaults of
:class:`~policies.grasping.centring.CentringConfig`, moves that put a finger into observed points ranked last),
the same without that demotion, or along x and the closing direction y (no demotion)."""


def make_policy(spec: str):
    """``antipodal``, ``ebm`` (the shipped checkpoint) or ``NAME=CHECKPOINT`` (an EBM checkpoint); an EBM spec
    may end in ``@LEVELSxSTEPS+REFINE`` for another Langevin schedule (``ebm@12x2+4``, ``mine=run/ckpt.pt@8x2+3``)
    and in ``^T`` for another energy (sampling) temperature (``ebm^0.3``, ``ebm@12x2+4^0.4``), then in ``,centre``
    ``,centre-keep`` or ``,centre-xy`` to centre the sampled grasps on the target points between the fingers (``ebm,centre``;
    :data:`CENTRING_OPTIONS`, :mod:`policies.grasping.centring`)."""
    from policies.grasping.antipodal import AntipodalGraspPolicy
    from policies.grasping.ebm.policy import EBMGraspPolicy

    full = spec
    spec, comma, option = spec.partition(",")
    if comma and option not in CENTRING_OPTIONS:
        raise ValueError(f"policy {full!r}: the options after ',' are {', '.join(CENTRING_OPTIONS)}, got {option!r}")
    centring = CENTRING_OPTIONS[option] if comma else None
    spec, _, temp = spec.partition("^")
    try:
        energy_t = float(temp) if temp else None
    except ValueError:
        raise ValueError(f"policy {full!r}: the part after '^' is an energy temperature (a number > 0), got {temp!r}") from None
    spec, _, schedule = spec.partition("@")
    sampler = parse_schedule(schedule) if schedule else None
    name, _, path = spec.partition("=")
    label = name + (f"@{schedule}" if schedule else "") + (f"^{temp}" if temp else "") + (f",{option}" if comma else "")
    if path:
        return label, EBMGraspPolicy(path, sampler=sampler, energy_temperature=energy_t, centring=centring)
    if name == "antipodal" and not schedule and not temp and not comma:
        return name, AntipodalGraspPolicy()
    if name == "ebm":
        return label, EBMGraspPolicy(sampler=sampler, energy_temperature=energy_t, centring=centring)
    raise ValueError(f"unknown policy {full!r}: use 'antipodal', 'ebm', NAME=CHECKPOINT.pt, the EBM ones optionally "
                     "with @LEVELSxSTEPS+REFINE, ^ENERGY_TEMPERATURE and ,centre")


def trials(setting: str, n: int, seed: int, names: list[str]):
    """(trial id, reset options builder) for a setting; isolated trials cycle through the object names."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        if setting == "isolated":
            name, yaw = names[i % len(names)], float(rng.uniform(-np.pi, np.pi))
            yield f"{name}@{yaw:+.2f}", seed + i, (lambda env, name=name, yaw=yaw: {"scene": env.unwrapped.world.single_object_scene(name, yaw=yaw)})
        else:
            yield f"seed{seed + i}", seed + i, (lambda env: {})


ENVS = {"ycb": ("ActiveGrasp-YCB-v0", {}), "training": ("ActiveGrasp-Procedural-v0", {"object_set": "training"})}
"""``--env`` choices: the YCB test objects (the default, what docs/ebm.md reports), or the training object set
(procedural + primitives), whose held-out objects (``--objects val:DATASET``) are a validation set that touches
no YCB object, for choosing settings before they are measured on YCB."""


def isolated_objects(env, spec: str) -> list[str]:
    """The object names isolated trials cycle through: ``all`` (every object of the env's set, sorted) or
    ``val:DATASET`` (the held-out objects of a grasp dataset's split that the env has, in the manifest's order)."""
    names = sorted(env.unwrapped.world.objects.names())
    if spec == "all":
        return names
    kind, _, path = spec.partition(":")
    if kind != "val" or not path:
        raise ValueError(f"--objects {spec!r}: expected 'all' or 'val:DATASET_DIR' (a grasp dataset's held-out objects)")
    manifest = Path(path) / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"--objects {spec!r}: {manifest} does not exist (make one with activegrasp data generate)")
    val = json.loads(manifest.read_text()).get("split", {}).get("val_objects") or []
    have = set(names)
    picked = [v for v in val if v in have]
    if not picked:
        raise ValueError(f"--objects {spec!r}: none of the {len(val)} held-out objects of {manifest} is in this env's "
                         f"object set (e.g. {names[:3]}); pick the env that made the dataset (--env training)")
    return picked


def run(settings: dict[str, int], policies: list[tuple[str, object]], seed: int, out: Path | None,
        rescore: list[tuple[str, object]] = (), env_name: str = "ycb", objects: str = "all") -> list[dict]:
    import gymnasium as gym

    import activegrasp_env  # noqa: F401
    from activegrasp_env.observation import views_from_observation
    from tqdm import tqdm

    records = []
    fh = out.open("w") if out else None
    try:
        for setting, n in settings.items():
            if n <= 0:
                continue
            env_id, env_kwargs = ENVS[env_name]
            env = gym.make(env_id, num_objects=1 if setting == "isolated" else 10, view_budget=0, **env_kwargs)
            names = isolated_objects(env, objects) if setting == "isolated" else []
            bar = tqdm(total=n * len(policies), desc=setting, unit="trial")
            tally: dict[str, list[int]] = {}
            try:
                for trial, s, options in trials(setting, n, seed, names):
                    scene = None
                    for pname, policy in policies:
                        t0 = time.perf_counter()
                        if scene is None:
                            obs, info = env.reset(seed=s, options=options(env))
                            scene = info["scene"]
                        else:  # the same trial again, from the same scene dict
                            obs, info = env.reset(seed=s, options={"scene": scene})
                        views = views_from_observation(obs)
                        t1 = time.perf_counter()
                        rows, p = policy.predict(views, max_grasps=env.unwrapped.max_grasps, seed=s)
                        t2 = time.perf_counter()
                        _, _, _, _, end = env.step((1, rows))
                        k = end["executed_index"]
                        rec = {"env": env_name, "setting": setting, "trial": trial, "seed": s, "target": info["target_name"], "policy": pname,
                               "outcome": end["outcome"], "reason": end["outcome_reason"], "executed_index": k,
                               "p_success": None if k < 0 or not np.isfinite(p[k]) else float(p[k]),
                               "decision_s": round(t2 - t1, 3), "trial_s": round(time.perf_counter() - t0, 3)}
                        if rescore and rec["p_success"] is not None:  # the executed grasp under other models
                            pts = model_points(views)
                            rec["p_rescored"] = {q: float(m.score(pts, rows[k:k + 1])[0]) for q, m in rescore}
                        records.append(rec)
                        if fh:
                            fh.write(json.dumps(rec) + "\n")
                            fh.flush()
                        bar.update(1)
                        tally.setdefault(pname, [0, 0])
                        tally[pname][0] += rec["outcome"] == "success"
                        tally[pname][1] += 1
                        bar.set_postfix_str(" ".join(f"{q} {k}/{m}" for q, (k, m) in tally.items()))
            finally:
                bar.close()
                env.close()
    finally:
        if fh:
            fh.close()
    return records


def report(records: list[dict]) -> str:
    """The Markdown tables of a list of trial records."""
    from policies.grasping.ebm.calibration import ece, ece_floor

    lines = []
    for setting in dict.fromkeys(r["setting"] for r in records):
        rs = [r for r in records if r["setting"] == setting]
        pols = list(dict.fromkeys(r["policy"] for r in rs))
        n_trials = len({r["trial"] for r in rs})
        lines += [f"**{setting}** ({n_trials} trials)", "",
                  "| policy | Success | Drop | Fail | Invalid | SR (95 % CI) | ECE(Bullet) | ECE if calibrated | mean p_S executed | decision s (median) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for q in pols:
            mine = [r for r in rs if r["policy"] == q]
            c = {o: sum(r["outcome"] == o for r in mine) for o in OUTCOMES}
            lo, hi = wilson(c["success"], len(mine))
            conf = [(r["p_success"], r["outcome"] == "success") for r in mine if r["p_success"] is not None]
            e = f"{ece(np.array([a for a, _ in conf]), np.array([b for _, b in conf])):.3f} ({len(conf)})" if conf else "-"
            mp = f"{np.mean([a for a, _ in conf]):.2f}" if conf else "-"
            fl = "{:.3f} ({:.3f})".format(*ece_floor(np.array([a for a, _ in conf]))) if conf else "-"
            lines.append(f"| {q} | {c['success']} | {c['drop']} | {c['fail']} | {c['invalid']} | "
                         f"{c['success'] / len(mine):.2f} ({lo:.2f}-{hi:.2f}) | {e} | {fl} | {mp} | "
                         f"{np.median([r['decision_s'] for r in mine]):.2f} |")
        for q in pols:
            mine = [r for r in rs if r["policy"] == q and r.get("p_rescored")]
            for alt in dict.fromkeys(a for r in mine for a in r["p_rescored"]):
                conf = np.array([r["p_rescored"][alt] for r in mine])
                hit = np.array([r["outcome"] == "success" for r in mine])
                own = np.array([r["p_success"] for r in mine])
                lines.append(f"- the {len(mine)} grasps {q} executed, scored by {alt}: ECE(Bullet) {ece(conf, hit):.3f} "
                             f"(mean p_S {conf.mean():.2f}); by {q} itself: {ece(own, hit):.3f} (mean p_S {own.mean():.2f}); "
                             f"success rate {hit.mean():.2f}")
        if len(pols) >= 2:
            ok = {(r["policy"], r["trial"]): r["outcome"] == "success" for r in rs}
            lines.append("")
            for i, a in enumerate(pols):
                for b in pols[i + 1:]:
                    both = [t for t in dict.fromkeys(r["trial"] for r in rs) if (a, t) in ok and (b, t) in ok]
                    only_a = sum(ok[(a, t)] and not ok[(b, t)] for t in both)
                    only_b = sum(ok[(b, t)] and not ok[(a, t)] for t in both)
                    lines.append(f"- {a} vs {b} on the same {len(both)} trials: only {a} succeeds on {only_a}, only {b} on {only_b}")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", nargs="+", default=["ebm", "antipodal"], help="antipodal, ebm, or NAME=CHECKPOINT")
    ap.add_argument("--isolated", type=int, default=30, help="isolated-object trials (cycling through the 30 objects)")
    ap.add_argument("--clutter", type=int, default=30, help="10-object clutter trials")
    ap.add_argument("--rescore", nargs="*", default=[], help="NAME=CHECKPOINT: also score each executed EBM grasp with these models")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--env", choices=sorted(ENVS), default="ycb", help="ycb (the test objects) or training (procedural + primitives)")
    ap.add_argument("--objects", default="all", help="isolated trials cycle through 'all' objects of the env, or "
                                                     "'val:DATASET' (a dataset's held-out objects: a validation set)")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--out", default=None, help="JSONL file of every trial")
    ap.add_argument("--from-jsonl", default=None, help="only print the tables of an earlier --out file")
    a = ap.parse_args(argv)
    if a.from_jsonl:
        print(report(read_jsonl(a.from_jsonl)))
        return 0
    import torch

    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    out = Path(a.out) if a.out else None
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
    recs = run({"isolated": a.isolated, "clutter": a.clutter}, [make_policy(s) for s in a.policies], a.seed, out,
               [make_policy(s) for s in a.rescore], a.env, a.objects)
    print(report(recs))
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
