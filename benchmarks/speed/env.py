"""Speed of ActiveGrasp-*-v0 at default settings: median reset, view step, grasp step and episode times.

Run: ``python -m benchmarks.speed.env [--env ActiveGrasp-YCB-v0] [--episodes 8] [--scene-source both]``

Seeded resets are timed for each scene source asked for: ``pool`` (a scene of the shipped pool, loaded
from its file) and ``generate`` (a scene dropped and settled from the seed). With ``both`` the two envs
take turns episode by episode, so both paths see the same machine load. ``--scenes DIR`` instead loads
fixed scene files, as the benchmark protocol does. Views are chosen at random among the available
candidates; grasps come from the antipodal policy (``--resets-only`` skips views and grasps).

``--vector N`` instead measures throughput of ``gymnasium.vector.AsyncVectorEnv`` with N workers started
with ``context="spawn"`` (the same episodes: random reachable views, antipodal grasps computed in the main
process), and prints agent steps/s and episodes/s.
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
from policies.episode import play_episode
from policies.grasping.antipodal import AntipodalGraspPolicy
from policies.views import RandomViewSelector

PHASES = ("scene", "initial_views", "candidates")


def _episode(env, policy, selector, seed: int, opts, resets_only: bool, t: dict, phases: dict) -> str:
    """Run one episode, appending its phase times; return the outcome."""
    t_ep = time.perf_counter()
    if resets_only:
        env.reset(seed=seed, options=opts)
        t["reset"].append(time.perf_counter() - t_ep)
        for k in PHASES:
            phases[k].append(env.unwrapped.timings[k])
        return "-"
    ep = play_episode(env, selector, policy, seed=seed, options=opts, reset_selector=False)
    for k in PHASES:
        phases[k].append(env.unwrapped.timings[k])
    t["reset"].append(ep.timings["reset"])
    t["view step"] += [a + b for a, b in zip(ep.timings["select"], ep.timings["view_step"])]
    t["grasp policy"].append(ep.timings["grasp_decision"])
    t["grasp step"].append(ep.timings["grasp_execution"])
    t["episode"].append(time.perf_counter() - t_ep)
    return ep.end["outcome"]


def vector_throughput(env_id: str, num_envs: int, batched_steps: int, seed: int) -> None:
    """Step an AsyncVectorEnv (spawn) with random reachable views then antipodal grasps; print the rates."""
    make = [lambda: gym.make(f"activegrasp_env:{env_id}")] * num_envs
    t0 = time.perf_counter()
    envs = gym.vector.AsyncVectorEnv(make, context="spawn")
    policy = AntipodalGraspPolicy()
    rng = np.random.default_rng(seed)
    selectors = [RandomViewSelector(seed=seed + i) for i in range(num_envs)]
    obs, _ = envs.reset(seed=[seed + i for i in range(num_envs)])
    t_start = time.perf_counter()
    resetting = np.zeros(num_envs, bool)  # NEXT_STEP autoreset: the step after an episode's end resets it
    agent_steps, episodes, outcomes = 0, 0, []
    for _ in range(batched_steps):
        actions = []
        for i in range(num_envs):
            o = {k: v[i] for k, v in obs.items()}
            if o["views_left"] > 0 and o["candidate_mask"].any():
                actions.append((0, np.int64(selectors[i].select(o))))
            else:
                actions.append((1, policy(views_from_observation(o), max_grasps=16, seed=int(rng.integers(2**31)))))
        obs, _, term, trunc, infos = envs.step(tuple(actions))
        agent_steps += int((~resetting).sum())
        done = (term | trunc) & ~resetting
        episodes += int(done.sum())
        outcomes += [str(infos["outcome"][i]) for i in np.flatnonzero(done)]
        resetting = term | trunc
    dt = time.perf_counter() - t_start
    envs.close()
    print(f"{env_id}: AsyncVectorEnv, {num_envs} workers, context='spawn', {batched_steps} batched steps "
          f"(start-up {t_start - t0:.1f} s incl. the first reset)")
    print(f"  {agent_steps / dt:.2f} agent steps/s, {episodes / dt:.3f} episodes/s, "
          f"{batched_steps / dt:.2f} batched steps/s over {dt:.1f} s; outcomes {outcomes}")


def main(argv: list[str] | None = None) -> None:
    """Run episodes and print median phase times per scene source."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="ActiveGrasp-Procedural-v0")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--scene-source", default="both", choices=["both", "pool", "generate"],
                    help="where seeded resets get their scenes (ignored with --scenes)")
    ap.add_argument("--scenes", default=None, help="directory of fixed scene files (as the benchmark protocol loads them)")
    ap.add_argument("--resets-only", action="store_true", help="time resets only (no view or grasp steps)")
    ap.add_argument("--vector", type=int, default=0, metavar="N", help="measure AsyncVectorEnv(context='spawn') with N workers")
    ap.add_argument("--vector-steps", type=int, default=24, help="batched steps of the --vector run")
    a = ap.parse_args(argv)
    if a.vector:
        vector_throughput(a.env, a.vector, a.vector_steps, a.seed)
        return
    if a.scenes:
        sources = ["files"]
    else:
        sources = ["pool", "generate"] if a.scene_source == "both" else [a.scene_source]
    envs = {s: gym.make(a.env, scene_source="generate" if s == "files" else s) for s in sources}
    policy = AntipodalGraspPolicy()
    scene_files = sorted(Path(a.scenes).glob("[0-9]*.json")) if a.scenes else []
    stats = {s: ({k: [] for k in ("reset", "view step", "grasp policy", "grasp step", "episode")}, {k: [] for k in PHASES}, [])
             for s in sources}
    for env in envs.values():
        env.reset(seed=a.seed - 1)  # warm-up: first-use costs (URDF parsing, caches) are not what we measure
    for ep in range(a.episodes):
        for s, env in envs.items():
            opts = {"scene": str(scene_files[ep % len(scene_files)])} if scene_files else None
            t, phases, outcomes = stats[s]
            outcomes.append(_episode(env, policy, RandomViewSelector(seed=a.seed + ep), a.seed + ep, opts, a.resets_only, t, phases))
    for env in envs.values():
        env.close()
    what = "resets only" if a.resets_only else "random views, antipodal grasps"
    print(f"{a.env}: {a.episodes} episodes per scene source, default settings (256 px, 128 candidates, budget 2), {what}")
    names = {"pool": "seeded, scene pool", "generate": "seeded, generated scenes", "files": f"scene files from {a.scenes}"}
    for s in sources:
        t, phases, outcomes = stats[s]
        print(f" {names[s]}:")
        for k, v in t.items():
            if v:
                print(f"  {k:<13} median {statistics.median(v):6.2f} s   (min {min(v):.2f}, max {max(v):.2f}, n={len(v)})")
        print("  reset phases: " + ", ".join(f"{k} {statistics.median(v):.2f} s" for k, v in phases.items()))
        if not a.resets_only:
            print(f"  outcomes: {outcomes}")


if __name__ == "__main__":
    main()
