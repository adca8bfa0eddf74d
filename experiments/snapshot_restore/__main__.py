"""Does restoring a snapshot taken after the initial views reproduce the trial? (`python -m experiments.snapshot_restore`)

For each of the first N paper100 trials, with one extra view at a fixed reachable candidate and the
``random+ebm-centred`` grasp policy at grasp seed 0, three runs from the same reset:

- ``reset``: reset, view, grasp (what the benchmark runner does);
- ``restored``: back to the snapshot taken after that reset, view, grasp;
- ``canonical`` pair: reset, snapshot and restore at once, view, grasp; then restore again, view, grasp.

It prints whether the views' pixels and the outcomes agree, and appends one JSON line per trial to
``experiments/snapshot_restore/results/probe.jsonl``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "probe.jsonl"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3, help="the first N trials of paper100 (default 3)")
    ap.add_argument("--candidate", type=int, default=0, help="which reachable candidate, by rank (default 0)")
    args = ap.parse_args(argv)

    import gymnasium as gym

    import activegrasp_env  # noqa: F401
    from activegrasp_env.ids import env_id_for
    from activegrasp_env.observation import views_from_observation
    from benchmarks.methods import build, parse_method
    from benchmarks.protocol import load_protocol, trial_list

    proto = load_protocol("paper100")
    kwargs = proto.env_kwargs(view_budget=1)
    env = gym.make(env_id_for(kwargs.pop("object_set")), disable_env_checker=True, **kwargs).unwrapped
    _, policy = build(parse_method("random+ebm-centred"))

    def view_and_grasp(trial, cand):
        obs, _, _, _, _ = env.step((0, cand))
        rows, _ = policy.predict(views_from_observation(obs), max_grasps=env.max_grasps, seed=0)
        _, _, _, _, end = env.step((1, np.asarray(rows, np.float64)))
        return obs, end["outcome"]

    def reset(trial):
        obs, _ = env.reset(seed=trial.seed, options={"scene": trial.scene_file, "target": trial.target})
        return obs, int(np.flatnonzero(obs["candidate_mask"])[args.candidate])

    same = lambda a, b: all(np.array_equal(a[k], b[k]) for k in ("rgb", "depth", "mask"))  # noqa: E731
    OUT.parent.mkdir(parents=True, exist_ok=True)
    for trial in trial_list(proto)[: args.trials]:
        t0 = time.perf_counter()
        _, cand = reset(trial)
        snap = env.snapshot()
        obs_reset, out_reset = view_and_grasp(trial, cand)
        env.restore(snap)
        obs_restored, out_restored = view_and_grasp(trial, cand)
        _, cand = reset(trial)
        snap = env.snapshot()
        env.restore(snap)
        obs_c1, out_c1 = view_and_grasp(trial, cand)
        env.restore(snap)
        obs_c2, out_c2 = view_and_grasp(trial, cand)
        row = {"trial": trial.index, "candidate": cand,
               "reset_vs_restored_pixels_equal": same(obs_reset, obs_restored),
               "outcome_reset": out_reset, "outcome_restored": out_restored,
               "canonical_pixels_equal": same(obs_c1, obs_c2), "outcome_canonical": [out_c1, out_c2],
               "seconds": round(time.perf_counter() - t0, 1)}
        print(json.dumps(row), flush=True)
        with open(OUT, "a") as f:
            f.write(json.dumps(row) + "\n")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
