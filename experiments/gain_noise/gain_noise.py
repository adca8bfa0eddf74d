"""How much of ActiveGrasp's choice is sampling noise (issue 30): per decision, the gain from independent grasp
batches, the half-batch cosine, and how often the best view survives a fresh batch.

    .venv/bin/python -m experiments.gain_noise --episodes 4 --grasps 512 1024 2048 --out experiments/gain_noise/results/noise.jsonl

The decisions are those of ``experiments.gain_terms``: ``ActiveGrasp-YCB-v0`` seeds 0..episodes-1, two decisions
each (the second after taking the view the first batch chose). At each decision and for each grasp count, two
batches (seeds s and s + 1) score every available candidate with ``GainConfig.reference(num_grasps=...)``;
a line per (decision, grasp count, folds) records both best views, the cosine of each batch's half gradients, the
times, and ``fresh_share``: for each batch's best view, the share of candidates the *other* batch scores higher
(an unbiased judge of the choice by the grasp term; a random pick scores 0.5 on average). Resumable: decisions already in the file are skipped.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym
    import torch

    import activegrasp_env  # noqa: F401
    from benchmarks.records import read_jsonl
    from policies.views import make_selector
    from policies.views.base import available
    from policies.views.episode_map import intrinsics_from_observation
    from policies.views.grasp_information import GainConfig, activegrasp_scores

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--grasps", type=int, nargs="+", default=[512, 1024, 2048])
    ap.add_argument("--folds", type=int, default=2, help="GainConfig.gradient_folds (2: the half-batch product)")
    ap.add_argument("--antithetic", action="store_true", help="SamplerConfig.antithetic: pairs with opposite noise")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default="experiments/gain_noise/results/noise.jsonl")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = ({(r["episode"], r["decision"], r["grasps"]) for r in read_jsonl(out)
             if r.get("folds", 2) == a.folds and r.get("antithetic", False) == a.antithetic} if out.exists() else set())
    torch.set_num_threads(a.threads)
    env = gym.make("ActiveGrasp-YCB-v0")
    sel = make_selector("activegrasp", threads=a.threads)
    try:
        for ep in range(a.episodes):
            obs, _ = env.reset(seed=ep)
            sel.reset(seed=ep)
            for decision in range(2):
                mask = available(obs)
                sel.update(obs)
                poses = np.asarray(obs["candidate_poses"], dtype=np.float64)[mask]
                idx = np.flatnonzero(mask)
                chosen = None
                for n in a.grasps:
                    cfg = GainConfig.reference(gradient_folds=a.folds)
                    cfg = dataclasses.replace(cfg, sampler=dataclasses.replace(cfg.sampler, num_grasps=n, antithetic=a.antithetic))
                    runs = []
                    for b in range(2):
                        t = time.perf_counter()
                        g, info = activegrasp_scores(sel.model, sel.mapper.map, sel.mapper.taken_views, poses,
                                                     intrinsics_from_observation(obs), cfg,
                                                     seed=1000 * ep + 10 * decision + b, render_cfg=sel.config.map.render)
                        runs.append((g, info, time.perf_counter() - t))
                    best = [int(idx[int(np.argmax(g))]) for g, _, _ in runs]
                    if chosen is None:
                        chosen = best[0]
                    if (ep, decision, n) in done:
                        continue
                    # the other batch's judgement of each batch's best view: the share of candidates it scores higher
                    fresh_share = [float(np.mean(runs[1 - b][0] > runs[1 - b][0][int(np.argmax(runs[b][0]))])) for b in range(2)]
                    rank_corr = float(np.corrcoef(np.argsort(np.argsort(runs[0][0])), np.argsort(np.argsort(runs[1][0])))[0, 1])
                    rec = {"episode": ep, "decision": decision, "grasps": n, "folds": a.folds, "antithetic": a.antithetic, "best": best, "same_best": best[0] == best[1],
                           "spearman": rank_corr, "fresh_share": fresh_share, "half_cosine": [r[1]["half_cosine"] for r in runs],
                           "seconds": [round(r[2], 2) for r in runs], "candidates": int(mask.sum())}
                    with open(out, "a") as f:
                        f.write(json.dumps(rec) + "\n")
                    print(rec, flush=True)
                obs, *_ = env.step((0, chosen))
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
