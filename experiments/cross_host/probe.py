"""Stage-by-stage bit fingerprints of the pipeline on paper100 trials, to tell which stages are bitwise portable.

For each trial: the scene as loaded (object poses), 2 s of simulation from there with the arm still (the
physics alone), the joint configuration the arm
reached for the initial views (IK: torch), the images of those views (renderer), the reachable-candidate mask
(IK), the grasp model's input points (numpy + numba FPS), the EBM's Langevin samples and p_S (torch), and the
FisherRF scores of the candidates (the Gaussian map and its Fisher: torch). Prints one JSON line per trial of
sha256 prefixes; run it under several instruction-set settings (run.sh does) and compare (compare.py).

    .venv/bin/python -m experiments.cross_host.probe --trials 5 > experiments/cross_host/records/native/probe.jsonl
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

import numpy as np
import torch


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()[:16]


def main(argv=None) -> int:
    import gymnasium as gym

    import activegrasp_env  # noqa: F401  (registers the envs)
    from activegrasp_env.observation import views_from_observation
    from activegrasp_env.point_sets import model_input_points
    from benchmarks.host import host_facts
    from benchmarks.protocol import load_protocol, trial_list
    from policies.grasping.registry import make_grasp_policy
    from policies.views.fisherrf import FisherRFSelector

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=5)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)  # as the runner's workers
    proto = load_protocol("paper100")
    kwargs = proto.env_kwargs(view_budget=proto.view_budget)
    kwargs.pop("object_set")
    env = gym.make("ActiveGrasp-YCB-v0", disable_env_checker=True, **kwargs)
    policy = make_grasp_policy("ebm-centred")
    fisher = FisherRFSelector()
    facts = host_facts()
    for trial in trial_list(proto)[: a.trials]:
        scene = json.loads(open(trial.scene_file).read())
        obs, info = env.reset(seed=trial.seed, options={"scene": scene, "target": trial.target})
        world = env.unwrapped.world
        views = views_from_observation(obs)
        row = {"trial": trial.index, "scene": trial.scene, "bits_key": facts["bits_key"], "aten": facts["aten_capability"],
               "numba": facts["numba_cpu"]}
        row["scene_poses"] = digest(*[p for _, p in world.object_poses()])
        row["arm_q"] = digest(world.arm.q())
        row["images"] = digest(*[np.asarray(v.depth) for v in views], *[np.asarray(v.rgb) for v in views])
        row["reachable"] = digest(np.asarray(obs["candidate_mask"], bool))
        row["num_reachable"] = int(np.asarray(obs["candidate_mask"]).sum())
        tgt = np.concatenate([v.points_world(np.asarray(v.target_mask, bool)) for v in views])
        bg = np.concatenate([v.points_world(~np.asarray(v.target_mask, bool)) for v in views])
        row["input_points"] = digest(model_input_points(tgt, bg))
        t = time.perf_counter()
        grasps, p = policy.predict(views, max_grasps=16, seed=trial.seed)
        t_grasps = time.perf_counter() - t
        row["ebm_grasps"] = digest(grasps)
        row["ebm_p_top"] = float(p[0]) if np.isfinite(p[0]) else None
        fisher.reset(trial.seed)
        t = time.perf_counter()
        scores = np.asarray(fisher.score(obs), dtype=np.float64)
        t_fisher = time.perf_counter() - t
        row["fisher_scores"] = digest(scores)
        row["fisher_best"] = int(np.nanargmax(np.where(np.asarray(obs["candidate_mask"], bool), scores, -np.inf)))
        t = time.perf_counter()
        world.step(480)  # 2 s of simulation with the arm still: the physics alone (objects, contacts, solver)
        row["physics_2s"] = digest(*[p for _, p in world.object_poses()])
        row["seconds"] = {"grasps": round(t_grasps, 3), "fisher": round(t_fisher, 3), "physics_2s": round(time.perf_counter() - t, 3)}
        print(json.dumps(row), flush=True)
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
