"""Are the benchmark's drops a narrow basin? (issue 32) Re-run drop-study trials to the grasp decision, then
execute the executed grasp and small perturbations of it by the free hand in the same clutter.

    python -m experiments.drop_basin [--drops 50] [--successes 30] [--out experiments/drop_basin/results/basin.jsonl]
    python -m experiments.drop_basin.report

If a dropped grasp's neighbours (a few degrees about the approach axis, a few millimetres across the fingers or
along the approach) mostly succeed, the drop is a narrow basin: a policy that prefers wide basins could avoid it.
If they drop too, the drop is a property of where the model puts the grasp, not of its fine placement.
Trials are those of experiments/drop_anatomy/results (the same protocol, method and seeds); resumable, one JSON
line per trial.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
STUDY = HERE.parent / "drop_anatomy" / "results"
OUT = HERE / "results" / "basin.jsonl"
ROTATIONS_DEG = (-8.0, -4.0, 4.0, 8.0)
"""Rotations of the grasp about its approach axis (z of the grasp frame)."""
SHIFTS_X_M = (-0.004, 0.004)
"""Shifts across the fingers (x of the grasp frame)."""
SHIFTS_Z_M = (-0.005, 0.005)
"""Shifts along the approach (+ is deeper)."""


def perturbations() -> list[tuple[str, np.ndarray]]:
    """(name, 4x4 transform in the grasp frame) of every perturbation, the identity first."""
    out = [("none", np.eye(4))]
    for d in ROTATIONS_DEG:
        a = np.deg2rad(d)
        T = np.eye(4)
        T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        out.append((f"rz{d:+.0f}deg", T))
    for axis, shifts in ((0, SHIFTS_X_M), (2, SHIFTS_Z_M)):
        for s in shifts:
            T = np.eye(4)
            T[axis, 3] = s
            out.append((f"{'xz'[axis // 2]}{s * 1000:+.0f}mm", T))
    return out


def chosen_trials(n_drops: int, n_successes: int) -> list[int]:
    rows = [json.loads(line) for p in sorted(STUDY.glob("drops.*.jsonl")) for line in p.read_text().splitlines()]
    rows.sort(key=lambda r: r["trial"])
    drops = [r["trial"] for r in rows if r["outcome"] == "drop"][:n_drops]
    succ = [r["trial"] for r in rows if r["outcome"] == "success"][:n_successes]
    return sorted(drops + succ)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default="paper400", help="the drop study's protocol (default; its first 100 trials are paper100's)")
    ap.add_argument("--method", default="random+ebm-centred", help="the drop study's method (default)")
    ap.add_argument("--drops", type=int, default=50)
    ap.add_argument("--successes", type=int, default=30)
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)

    import gymnasium as gym
    import torch

    torch.set_num_threads(1)
    import activegrasp_env  # noqa: F401
    from activegrasp_env.geometry import matrix_to_pose
    from activegrasp_env.ids import env_id_for
    from activegrasp_env.world import World
    from benchmarks.methods import build, parse_method
    from benchmarks.protocol import load_protocol, trial_list
    from experiments.drop_anatomy.__main__ import SnapshotBeforeGrasp, scene_as_it_lies
    from experiments.drop_anatomy.geometry import grasp_matrix
    from policies.episode import play_episode

    proto, method = load_protocol(a.protocol), parse_method(a.method)
    trials = {t.index: t for t in trial_list(proto)}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    seen = {json.loads(line)["trial"] for line in out.read_text().splitlines() if line.strip()} if out.exists() else set()
    kwargs = proto.env_kwargs(view_budget=method.view_budget(proto.view_budget))
    env = gym.make(env_id_for(kwargs.pop("object_set")), max_episode_steps=max(129, kwargs["view_budget"] + 1),
                   disable_env_checker=True, **kwargs)
    selector, policy = build(method)
    hand = World(dataclasses.replace(env.unwrapped.world_config, gripper="free_hand"))
    todo = [i for i in chosen_trials(a.drops, a.successes) if i not in seen]
    with out.open("a") as f:
        for n, i in enumerate(todo):
            trial, t0 = trials[i], time.perf_counter()
            wrapped = SnapshotBeforeGrasp(policy, env)
            ep = play_episode(env, selector, wrapped, seed=trial.seed,
                              options={"scene": trial.scene_file, "target": trial.target})
            rec = {"trial": i, "protocol": proto.name, "target": trial.target_name, "outcome": ep.end["outcome"],
                   "p_success": ep.executed_p_success}
            k = int(ep.end["executed_index"])
            if k >= 0:
                row = np.asarray(ep.grasps[k], dtype=np.float64)
                u = env.unwrapped
                u.restore(wrapped.snapshot)
                clutter = scene_as_it_lies(u.world, u.world.scene)
                G = grasp_matrix(row)
                rec["replays"] = {}
                for name, P in perturbations():
                    pos, quat = matrix_to_pose(G @ P)
                    hand.load_scene(clutter)
                    res = hand.execute_grasp_rows(np.concatenate([pos, quat, row[7:8]])[None])
                    rec["replays"][name] = res.outcome.name.lower()
            rec["wall_s"] = round(time.perf_counter() - t0, 2)
            f.write(json.dumps(rec) + "\n")
            f.flush()
            print(f"[{n + 1}/{len(todo)}] trial {i}: {rec['outcome']:8s} {rec.get('replays', {})} ({rec['wall_s']:.0f} s)",
                  file=sys.stderr, flush=True)
    env.close()
    hand.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
