"""Calibrate the grasp model's temperature on grasps the env executes (``python -m benchmarks.calibrate_ebm``).

The model's probabilities must be calibrated *in the simulator*: a top-ranked grasp given p_S = 0.7 should
succeed 70 % of the time when the env executes it. Temperature scaling on the labelled grasps of the
validation split is not enough for that: the grasps the policy executes are the best of 512 Langevin samples
(selected for high p_S), on the env's views, executed by the arm. So this script runs that exact pipeline on
scenes of a **training-distribution** env (procedural objects by default; never the YCB test objects): reset
(the 2 fixed initial views), the ``ebm`` policy's ranked grasps, execution; it keeps the executed row's
logits (before any temperature) and outcome (Invalid trials, where no row was executed, are skipped), fits
the **calibration temperature** T_cal by the outcomes' negative log-likelihood, and writes the model with
``meta["calibration_temperature"] = T_cal``: the policy then reports (and ranks by) p_S at T_cal, while its
Langevin sampling keeps the energy's own temperature (calibration does not blur the samples). ``--apply-to``
writes T_cal onto another file with the same weights (e.g. one whose energy temperature was fitted on the
val split). Every trial is appended to ``--jsonl``; a rerun with the same file resumes (and only refits).

    python -m benchmarks.calibrate_ebm --model assets/models/ebm_uncalibrated.pt --trials 60 --out assets/models/ebm.pt
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym
    import torch
    from tqdm import tqdm

    import activegrasp_env  # noqa: F401
    from activegrasp_env.observation import views_from_observation
    from benchmarks.grasp_compare import _model_points
    from policies.grasping.ebm import se3
    from policies.grasping.ebm.calibration import ece, fit_temperature, probabilities
    from policies.grasping.ebm.checkpoint import read_checkpoint, save_checkpoint
    from policies.grasping.ebm.losses import sigma_of
    from policies.grasping.ebm.policy import EBMGraspPolicy, load_model

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="assets/models/ebm_uncalibrated.pt", help="the model to calibrate (its temperature is replaced)")
    ap.add_argument("--env", default="ActiveGrasp-Procedural-v0", help="a training-distribution env (not the YCB test objects)")
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--seed", type=int, default=5000, help="first env seed (disjoint from the benchmark's)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--jsonl", default="results/calibration/trials.jsonl")
    ap.add_argument("--apply-to", default=None, help="write T_cal onto this model file's weights and energy (default: --model)")
    ap.add_argument("--out", required=True, help="the calibrated model file to write")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    policy = EBMGraspPolicy(a.model)
    model = policy.model
    path = Path(a.jsonl)
    path.parent.mkdir(parents=True, exist_ok=True)
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # a partly written last line
            done[r["seed"]] = r
    env = gym.make(a.env, view_budget=0)
    t0 = time.perf_counter()
    try:
        with path.open("a") as fh:
            for s in tqdm(range(a.seed, a.seed + a.trials), desc="calibration trials", unit="trial"):
                if s in done:
                    continue
                obs, info = env.reset(seed=s)
                views = views_from_observation(obs)
                rows, p = policy.predict(views, env.unwrapped.max_grasps, seed=s)
                _, _, _, _, end = env.step((1, rows))
                k = end["executed_index"]
                rec = {"seed": s, "target": info["target_name"], "outcome": end["outcome"], "executed_index": k, "logits": None}
                if k >= 0:
                    with torch.no_grad():
                        pts = torch.as_tensor(np.asarray(_model_points(views), np.float32))[None]
                        T, w = se3.rows_to_poses(torch.as_tensor(rows[k:k + 1], dtype=torch.float32)[None])
                        logit = model.net.logits(model.encode(pts), T, w, float(sigma_of(policy.sampler.k_min)))[0, 0]
                    rec["logits"] = [float(x) for x in logit]
                    rec["p_success"] = float(p[k])
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                done[s] = rec
    finally:
        env.close()
    used = [done[s] for s in range(a.seed, a.seed + a.trials) if s in done and done[s]["logits"] is not None]
    if len(used) < 10:
        raise SystemExit(f"only {len(used)} executed grasps: too few to fit a temperature")
    logits = torch.tensor([r["logits"] for r in used], dtype=torch.float64)
    y = np.array([r["outcome"] == "success" for r in used])
    t_old = float(model.temperature.detach())
    t_new = fit_temperature(logits, y)
    before, after = probabilities(logits, t_old), probabilities(logits, t_new)
    base = a.apply_to or a.model
    state = read_checkpoint(base)
    target = load_model(base)
    if any(not torch.equal(x, y_) for (k, x), y_ in zip(target.net.state_dict().items(), model.net.state_dict().values())):
        raise SystemExit(f"--apply-to {base}: its weights differ from {a.model}'s, whose logits were fitted")
    meta = dict(state.get("meta") or {})
    meta.update(calibration_temperature=t_new,
                calibration_source=(f"fitted by NLL on {len(used)} top-ranked grasps executed by the arm in {a.env} "
                                    f"(seeds {a.seed}-{a.seed + a.trials - 1}, sampled by {a.model} at T={t_old:.3f}; "
                                    f"success rate {y.mean():.2f}); benchmarks/calibrate_ebm.py"))
    save_checkpoint(a.out, target, state["network_config"], state["step"], meta=meta)
    print(f"{len(used)} executed grasps of {a.trials} trials, success rate {y.mean():.2f}; "
          f"T_cal = {t_new:.3f} (energy temperature of {base}: {float(target.temperature.detach()):.3f}); on these grasps: "
          f"mean p_S {before.mean():.2f} -> {after.mean():.2f}, ECE {ece(before, y):.3f} -> {ece(after, y):.3f}; "
          f"wrote {a.out} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
