"""Calibrate the grasp model's temperature on grasps the env executes (``python -m experiments.calibrate_ebm``).

The model's probabilities must be calibrated *in the simulator*: a top-ranked grasp given p_S = 0.7 should
succeed 70 % of the time when the env executes it. Temperature scaling on the labelled grasps of the
validation split is not enough for that: the grasps the policy executes are the best of 512 Langevin samples
(selected for high p_S), on the env's views, executed by the arm. So this script runs that exact pipeline:
reset (the 2 fixed initial views), the ``ebm`` policy's ranked grasps, execution; it keeps the executed row's
logits (before any temperature) and outcome (Invalid trials, where no row was executed, are skipped), fits
the **calibration temperature** T_cal by the outcomes' negative log-likelihood, and writes the model with
``meta["calibration_temperature"] = T_cal``: the policy then reports (and ranks by) p_S at T_cal, while its
Langevin sampling keeps the energy's own temperature (calibration does not blur the samples). ``--apply-to``
writes T_cal onto another file with the same weights (e.g. one whose energy temperature was fitted on the
val split). Every trial is appended to ``--jsonl``; a rerun with the same file resumes (and only refits).

Where the grasps come from (``--env``, ``--setting``, ``--seed``):

* ``ActiveGrasp-Procedural-v0`` (the default): training-distribution objects, the env's seeded scenes;
* ``ActiveGrasp-YCB-v0``: the YCB objects, with ``--setting clutter`` (the env's seeded 10-object scenes),
  ``isolated`` (one object alone, cycling through the 30, a seeded yaw; as in :mod:`experiments.grasp_compare`)
  or ``mixed`` (even trials isolated, odd ones clutter). Pick seeds disjoint from every evaluation: the
  benchmark's scene files are seeds 0-19, ``grasp_compare`` uses 0-159; 7000 and up are free. The YCB objects
  are the same 30 that are evaluated on (there are no others), so a YCB calibration is *in-domain*: the
  script therefore also reports a 2-fold **object-held-out** check (T fitted on the grasps of half the
  objects, ECE measured on the other half's), which says how much of the gain survives on unseen objects.

    python -m experiments.calibrate_ebm --model assets/models/ebm_uncalibrated.pt --trials 60 --out assets/models/ebm.pt
    python -m experiments.calibrate_ebm --model assets/models/ebm_uncalibrated.pt --env ActiveGrasp-YCB-v0 \
        --setting mixed --seed 7000 --trials 120 --jsonl experiments/calibrate_ebm/results/ycb_trials.jsonl --out assets/models/ebm_ycbcal.pt

Issue 32, item 4 (calibration where it is used): the benchmark's own pipeline on training objects, i.e. centring
(``--centring``) and 2 random views after the initial ones (``--views 2``), and a post-hoc calibrator of the
reported p_S (``--calibrator platt`` or ``isotonic``, :mod:`policies.grasping.ebm.calibrators`) written into
``meta["calibrator"]``, with its 5-fold cross-validated ECE beside the other kinds':

    python -m experiments.calibrate_ebm --model assets/models/ebm.pt --object-set training --centring --views 2 \
        --calibrator platt --seed 9000 --trials 300 --jsonl experiments/calibrate_ebm/results/training_v2.jsonl \
        --out /tmp/ebm_platt.pt

(On the procedural objects alone the pipeline succeeded on 12 of 12 first trials: too easy to calibrate for
YCB clutter; ``training`` adds the primitives.)
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks.records import read_jsonl

def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym
    import torch
    from tqdm import tqdm

    import activegrasp_env  # noqa: F401
    from activegrasp_env.observation import views_from_observation
    from policies.grasping.ebm.policy import model_points
    from policies.grasping.ebm import se3
    from policies.grasping.ebm.calibration import ece, ece_floor, fit_temperature, probabilities
    from policies.grasping.ebm.checkpoint import read_checkpoint, save_checkpoint
    from policies.grasping.ebm.losses import sigma_of
    from policies.grasping.ebm.policy import EBMGraspPolicy, load_model

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="assets/models/ebm_uncalibrated.pt", help="the model to calibrate (its temperature is replaced)")
    ap.add_argument("--env", default="ActiveGrasp-Procedural-v0", help="a training-distribution env (not the YCB test objects)")
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--setting", choices=SETTINGS, default="clutter",
                    help="YCB env only: clutter (seeded 10-object scenes), isolated (one object alone) or mixed (alternating)")
    ap.add_argument("--seed", type=int, default=5000, help="first env seed (disjoint from the benchmark's)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--jsonl", nargs="+", default=["experiments/calibrate_ebm/results/trials.jsonl"],
                    help="trial records: new trials are appended to the first file; every file is read (resume, --fit-only)")
    ap.add_argument("--fit-only", action="store_true",
                    help="run no trial: fit on every executed grasp of the --jsonl files (e.g. shards run side by side)")
    ap.add_argument("--apply-to", default=None, help="write T_cal onto this model file's weights and energy (default: --model)")
    ap.add_argument("--out", required=True, help="the calibrated model file to write")
    ap.add_argument("--object-set", default=None, choices=("procedural", "primitives", "training"),
                    help="the env's object set instead of its own (training = procedural + primitives, the grasp "
                         "data's objects; never YCB here)")
    ap.add_argument("--centring", action="store_true", help="the policy centres its grasps (ebm-centred's pipeline)")
    ap.add_argument("--views", type=int, default=0,
                    help="random views taken after the 2 initial ones, as the benchmark's random rows (default 0)")
    ap.add_argument("--calibrator", choices=("temperature", *CALIBRATORS), default="temperature",
                    help="temperature: refit T_cal (meta calibration_temperature); platt / isotonic: a post-hoc map of "
                         "the reported p_S (meta calibrator, policies/grasping/ebm/calibrators.py), T_cal kept")
    a = ap.parse_args(argv)
    if a.views < 0:
        raise SystemExit(f"--views must be >= 0, got {a.views}")
    torch.set_num_threads(a.threads)
    policy = EBMGraspPolicy(a.model, centring=a.centring or None)
    pipeline = {"centring": bool(a.centring), "views": int(a.views)}
    if a.object_set:
        pipeline["object_set"] = a.object_set
    env_kwargs = {"object_set": a.object_set} if a.object_set else {}
    model = policy.model
    path = Path(a.jsonl[0])
    path.parent.mkdir(parents=True, exist_ok=True)
    done = {}
    for f in map(Path, a.jsonl):
        if not f.exists():
            if a.fit_only:
                raise SystemExit(f"--fit-only: {f} does not exist")
            continue
        for r in read_jsonl(f):  # a torn last line is left out
            if r.get("env", a.env) != a.env:
                raise SystemExit(f"{f}: seed {r['seed']} was run in {r['env']}, this calibration is in {a.env}")
            got = {"centring": r.get("centring", False), "views": r.get("views", 0),
                   **({"object_set": r["object_set"]} if "object_set" in r else {})}
            if got != pipeline:
                raise SystemExit(f"{f}: seed {r['seed']} was run with {got}, this calibration with {pipeline}")
            done[r["seed"]] = r
    ycb = "YCB" in a.env
    if a.setting != "clutter" and not ycb:
        raise SystemExit(f"--setting {a.setting} needs the YCB env (--env ActiveGrasp-YCB-v0); {a.env} has only its seeded scenes")
    if a.object_set and ycb:
        raise SystemExit("--object-set is for the procedural env: the YCB env's objects are the benchmark's")
    envs = {} if a.fit_only else {"clutter": gym.make(a.env, view_budget=a.views, **env_kwargs)}
    if a.setting != "clutter" and not a.fit_only:
        envs["isolated"] = gym.make(a.env, view_budget=a.views, num_objects=1, **env_kwargs)
    from policies.views.random import RandomViewSelector

    chooser = RandomViewSelector()
    t0 = time.perf_counter()
    try:
        with path.open("a") as fh:
            plan = [] if a.fit_only else trial_plan(a.setting, a.seed, a.trials, envs)
            for s, setting, options in tqdm(list(plan), desc="calibration trials", unit="trial", disable=a.fit_only):
                if s in done:
                    continue
                env = envs[setting]
                obs, info = env.reset(seed=s, options=options)
                chooser.reset(s)
                while int(obs["views_left"]) > 0 and np.asarray(obs["candidate_mask"]).any():
                    obs, *_ = env.step((0, int(chooser.select(obs))))
                views = views_from_observation(obs)
                rows, p = policy.predict(views, env.unwrapped.max_grasps, seed=s)
                _, _, _, _, end = env.step((1, rows))
                k = end["executed_index"]
                rec = {"seed": s, "env": a.env, "setting": setting, "target": info["target_name"], "outcome": end["outcome"],
                       "executed_index": k, "logits": None, **pipeline}
                if k >= 0:
                    with torch.no_grad():
                        pts = torch.as_tensor(np.asarray(model_points(views), np.float32))[None]
                        T, w = se3.rows_to_poses(torch.as_tensor(rows[k:k + 1], dtype=torch.float32)[None])
                        logit = model.net.logits(model.encode(pts), T, w, float(sigma_of(policy.sampler.k_min)))[0, 0]
                    rec["logits"] = [float(x) for x in logit]
                    rec["p_success"] = float(p[k])
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                done[s] = rec
    finally:
        for env in envs.values():
            env.close()
    seeds = sorted(done) if a.fit_only else [s for s in range(a.seed, a.seed + a.trials) if s in done]
    used = [done[s] for s in seeds if done[s]["logits"] is not None]
    if len(used) < 10:
        what = "a temperature" if a.calibrator == "temperature" else f"a {a.calibrator} calibrator"
        raise SystemExit(f"only {len(used)} executed grasps: too few to fit {what}")
    if a.calibrator != "temperature":
        return write_posthoc(a, used, seeds, t0)
    logits = torch.tensor([r["logits"] for r in used], dtype=torch.float64)
    y = np.array([r["outcome"] == "success" for r in used])
    # the temperature the sampled grasps were ranked and reported at: the model's calibration one if it has one
    t_old = float(model.calibration_temperature or model.temperature.detach())
    t_new = fit_temperature(logits, y)
    before, after = probabilities(logits, t_old), probabilities(logits, t_new)
    base = a.apply_to or a.model
    state = read_checkpoint(base)
    target = load_model(base)
    if any(not torch.equal(x, y_) for (k, x), y_ in zip(target.net.state_dict().items(), model.net.state_dict().values())):
        raise SystemExit(f"--apply-to {base}: its weights differ from {a.model}'s, whose logits were fitted")
    meta = dict(state.get("meta") or {})
    settings = sorted({r.get("setting", "clutter") for r in used})
    where = a.env if not ycb else f"{a.env} ({' + '.join(settings)} scenes)"
    span = f"{len(seeds)} trials, seeds {_ranges(seeds)}"
    meta.update(calibration_temperature=t_new,
                calibration_source=(f"fitted by NLL on {len(used)} top-ranked grasps executed by the arm in {where} "
                                    f"({span}, sampled by {a.model} at T={t_old:.3f}; "
                                    f"success rate {y.mean():.2f}); experiments/calibrate_ebm/calibrate_ebm.py"))
    save_checkpoint(a.out, target, state["network_config"], state["step"], meta=meta)
    print(f"{len(used)} executed grasps of {len(seeds)} trials, success rate {y.mean():.2f}; "
          f"T_cal = {t_new:.3f} (energy temperature of {base}: {float(target.temperature.detach()):.3f}); on these grasps: "
          f"mean p_S {before.mean():.2f} -> {after.mean():.2f}, ECE {ece(before, y):.3f} -> {ece(after, y):.3f} "
          f"(a perfectly calibrated model would show {ece_floor(after)[0]:.3f} here); "
          f"wrote {a.out} ({time.perf_counter() - t0:.0f} s)")
    folds = object_folds([r["target"] for r in used])
    if folds is not None:
        for line in held_out_report(logits, y, folds, t_old):
            print(line)
    return 0


SETTINGS = ("clutter", "isolated", "mixed")
CALIBRATORS = ("platt", "isotonic")


def write_posthoc(a, used: list[dict], seeds: list[int], t0: float) -> int:
    """Fit a post-hoc calibrator of the reported p_S on the executed grasps and write it into the model's meta."""
    from policies.grasping.ebm.calibrators import cross_validated, fit
    from policies.grasping.ebm.checkpoint import read_checkpoint, save_checkpoint
    from policies.grasping.ebm.policy import load_model

    p = np.array([r["p_success"] for r in used], dtype=np.float64)
    y = np.array([r["outcome"] == "success" for r in used], dtype=np.float64)
    cal = fit(a.calibrator, p, y)
    cv = cross_validated(p, y, folds=5, seed=0)
    base = a.apply_to or a.model
    state = read_checkpoint(base)
    meta = dict(state.get("meta") or {})
    meta["calibrator"] = cal.to_dict()
    meta["calibrator_source"] = (f"{a.calibrator} fitted on the reported p_S of {len(used)} top-ranked grasps executed by "
                                 f"the arm in {a.env}{' with object set ' + a.object_set if a.object_set else ''} ({len(seeds)} trials, seeds {_ranges(seeds)}; centring "
                                 f"{'on' if a.centring else 'off'}, {a.views} random views after the initial ones; "
                                 f"success rate {y.mean():.2f}); experiments/calibrate_ebm/calibrate_ebm.py")
    save_checkpoint(a.out, load_model(base), state["network_config"], state["step"], meta=meta)
    print(f"{len(used)} executed grasps of {len(seeds)} trials, success rate {y.mean():.2f}, mean p_S {p.mean():.2f}; "
          f"{a.calibrator} fitted; 5-fold cross-validated ECE as is {cv['none']['ece']:.3f}, platt {cv['platt']['ece']:.3f}, "
          f"isotonic {cv['isotonic']['ece']:.3f} (NLL {cv['none']['nll']:.3f} / {cv['platt']['nll']:.3f} / "
          f"{cv['isotonic']['nll']:.3f}); wrote {a.out} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _ranges(seeds: list[int]) -> str:
    """``[1, 2, 3, 7, 8]`` -> ``"1-3, 7-8"``."""
    out, start = [], None
    for i, s in enumerate(seeds):
        if start is None:
            start = s
        if i + 1 == len(seeds) or seeds[i + 1] != s + 1:
            out.append(f"{start}-{s}" if s != start else str(s))
            start = None
    return ", ".join(out)


def trial_plan(setting: str, seed: int, n: int, envs: dict):
    """(seed, setting, reset options) of the ``n`` trials from ``seed``: the env's seeded scenes, or (YCB) one
    object alone cycling through the set with a seeded yaw, or both alternating (even trials isolated)."""
    from experiments.grasp_compare.grasp_compare import trials

    if setting == "clutter":
        return [(s, "clutter", None) for s in range(seed, seed + n)]
    env = envs["isolated"]
    names = sorted(env.unwrapped.world.objects.names())
    iso = [(s, opts(env)) for _, s, opts in trials("isolated", n, seed, names)]
    if setting == "isolated":
        return [(s, "isolated", o) for s, o in iso]
    return [(s, "isolated", o) if (s - seed) % 2 == 0 else (s, "clutter", None) for s, o in iso]


def object_folds(targets: list[str]) -> np.ndarray | None:
    """Fold (0 or 1) of each grasp by its target object (sorted names, alternating), or None under 4 objects."""
    names = sorted(set(targets))
    if len(names) < 4:
        return None
    fold = {n: i % 2 for i, n in enumerate(names)}
    return np.array([fold[t] for t in targets])


def held_out_report(logits, y: np.ndarray, folds: np.ndarray, t_old: float) -> list[str]:
    """Per fold: T fitted on the other fold's objects, and the ECE on this fold's grasps before and after."""
    from policies.grasping.ebm.calibration import ece, fit_temperature, probabilities

    out = []
    for f in (0, 1):
        test, train = folds == f, folds != f
        if train.sum() < 10 or test.sum() == 0:
            continue
        t = fit_temperature(logits[torch_mask(train)], y[train])
        p_old, p_new = probabilities(logits[torch_mask(test)], t_old), probabilities(logits[torch_mask(test)], t)
        out.append(f"object-held-out fold {f}: T fitted on {int(train.sum())} grasps of the other objects = {t:.3f}; "
                   f"on this fold's {int(test.sum())} grasps (SR {y[test].mean():.2f}): mean p_S {p_old.mean():.2f} -> "
                   f"{p_new.mean():.2f}, ECE {ece(p_old, y[test]):.3f} -> {ece(p_new, y[test]):.3f}")
    return out


def torch_mask(mask: np.ndarray):
    import torch

    return torch.as_tensor(mask, dtype=torch.bool)


if __name__ == "__main__":
    raise SystemExit(main())
