"""Speed of ActiveGrasp-*-v0 at default settings: median reset, view step, grasp step and episode times.

Run: ``python -m benchmarks.env_speed [--env ActiveGrasp-Procedural-v0] [--episodes 8]``
Views are chosen at random among the available candidates; grasps come from the antipodal policy.
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import activegrasp_env  # noqa: F401
from activegrasp_env.observation import views_from_observation
from policies.grasping.antipodal import AntipodalGraspPolicy


def main(argv: list[str] | None = None) -> None:
    """Run episodes and print median phase times."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="ActiveGrasp-Procedural-v0")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--scenes", default=None, help="directory of fixed scene files (as the benchmark protocol loads them)")
    a = ap.parse_args(argv)
    env = gym.make(a.env)
    policy = AntipodalGraspPolicy()
    rng = np.random.default_rng(a.seed)
    t = {"reset": [], "view step": [], "grasp policy": [], "grasp step": [], "episode": []}
    phases = {"scene": [], "initial_views": [], "candidates": []}
    outcomes = []
    scene_files = sorted(Path(a.scenes).glob("[0-9]*.json")) if a.scenes else []
    env.reset(seed=a.seed - 1)  # warm-up: first-use costs (URDF parsing, caches) are not what we measure
    for ep in range(a.episodes):
        t_ep = time.perf_counter()
        opts = {"scene": str(scene_files[ep % len(scene_files)])} if scene_files else None
        obs, _ = env.reset(seed=a.seed + ep, options=opts)
        t["reset"].append(time.perf_counter() - t_ep)
        for k in phases:
            phases[k].append(env.unwrapped.timings[k])
        while obs["views_left"] > 0 and obs["candidate_mask"].any():
            s = time.perf_counter()
            obs, *_ = env.step((0, int(rng.choice(np.flatnonzero(obs["candidate_mask"])))))
            t["view step"].append(time.perf_counter() - s)
        s = time.perf_counter()
        grasps = policy(views_from_observation(obs), max_grasps=env.unwrapped.max_grasps, seed=ep)
        t["grasp policy"].append(time.perf_counter() - s)
        s = time.perf_counter()
        _, _, _, _, info = env.step((1, grasps))
        t["grasp step"].append(time.perf_counter() - s)
        t["episode"].append(time.perf_counter() - t_ep)
        outcomes.append(info["outcome"])
    env.close()
    src = f"scenes from {a.scenes}" if a.scenes else "scenes generated from seeds"
    print(f"{a.env}: {a.episodes} episodes, default settings (256 px, 128 candidates, budget 2), {src}")
    for k, v in t.items():
        print(f"  {k:<13} median {statistics.median(v):6.2f} s   (min {min(v):.2f}, max {max(v):.2f}, n={len(v)})")
    print("  reset phases: " + ", ".join(f"{k} {statistics.median(v):.2f} s" for k, v in phases.items()))
    print(f"  outcomes: {outcomes}")


if __name__ == "__main__":
    main()
