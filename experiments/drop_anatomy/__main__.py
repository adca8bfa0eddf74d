"""Why benchmark grasps drop (issue 32, item 1): run a protocol's trials, and for every executed grasp measure
what lies between the fingers and re-execute it by the free hand in the same clutter, on the target alone, and
on the target alone at the Franka Hand's 70 N.

    python -m experiments.drop_anatomy [--protocol paper100] [--method random+ebm-centred] [--drops 50]
    python -m experiments.drop_anatomy --shard 0/2 --drops 25 --out experiments/drop_anatomy/results/drops.0.jsonl &
    python -m experiments.drop_anatomy --shard 1/2 --drops 25 --out experiments/drop_anatomy/results/drops.1.jsonl
    python -m experiments.drop_anatomy.report            # results.md and drop_classes.png from the records

Each trial is the benchmark's own (the protocol's scene, target and seed, :func:`policies.episode.play_episode`),
with the env snapshotted just before the grasp decision, so the re-executions start from the state the arm
grasped in. Resumable: one JSON line per trial in ``--out``; trials already there are skipped. Stops after
``--drops`` drops (counting the ones already recorded) or at ``--max-trials``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from .geometry import ALONE_MAX_MOVE, classify, grasp_matrix, measure

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "drops.jsonl"
SURFACE_POINTS = 4000
"""Points sampled on each object's true surface (seeded: the same points every run)."""
ALONE_SETTLE_S = 1.0
"""Simulated seconds the lone target rests on the table before the grasp (it may have leant on a neighbour)."""
FRANKA_HAND_MAX_FORCE = 70.0
"""The Franka Hand's continuous grasping force (N; 140 N peak), against the simulator's ``close_force`` (40 N)."""


class SnapshotBeforeGrasp:
    """A grasp policy wrapper that snapshots the env when the episode asks for its grasp decision (the policy is
    observation-only, so the world is the one the grasp is executed in)."""

    def __init__(self, policy, env):
        self.policy, self.env, self.snapshot = policy, env, None

    def predict(self, views, max_grasps: int = 16, seed: int | None = None):
        self.snapshot = self.env.unwrapped.snapshot()
        return self.policy.predict(views, max_grasps=max_grasps, seed=seed)


def surfaces(world, scene) -> list[tuple[np.ndarray, np.ndarray]]:
    """(points, normals) on every scene object's true surface where it lies now."""
    from activegrasp_env.objects.meshes import body_mesh

    out = []
    for i, (body, obj) in enumerate(zip(world.body_ids, scene.objects)):
        spec = world.object_spec(obj.name, obj.scale)
        mesh = body_mesh(world.client, body, spec.urdf_path, spec.scale)
        rng = np.random.default_rng(1000 + i)
        face_areas = mesh.area_faces / mesh.area_faces.sum()
        faces = rng.choice(len(face_areas), size=SURFACE_POINTS, p=face_areas)
        uv = rng.random((SURFACE_POINTS, 2))
        flip = uv.sum(1) > 1
        uv[flip] = 1 - uv[flip]
        tri = mesh.triangles[faces]
        pts = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
        out.append((pts, mesh.face_normals[faces]))
    return out


def scene_as_it_lies(world, scene, only_target: bool = False):
    """The scene with every object at its pose now (or the target alone, as object 0)."""
    from activegrasp_env.geometry import matrix_to_pose
    from activegrasp_env.scene import Scene, SceneObject

    objs = []
    for i, (obj, (_, T)) in enumerate(zip(scene.objects, world.object_poses())):
        if only_target and i != scene.target:
            continue
        pos, quat = matrix_to_pose(T)
        objs.append(SceneObject(name=obj.name, scale=obj.scale, position=tuple(map(float, pos)),
                                orientation=tuple(map(float, quat))))
    target = 0 if only_target else scene.target
    return Scene(object_set=scene.object_set, objects=tuple(objs), target=target, seed=scene.seed)


def replay(hand_world, scene, row: np.ndarray, alone: bool) -> dict:
    """The grasp ``row`` executed by a free-hand world in ``scene``; alone: let the target settle first and move
    the grasp with it."""
    from activegrasp_env.geometry import invert

    hand_world.load_scene(scene)
    moved = 0.0
    if alone:
        T0 = hand_world.object_poses()[0][1]
        hand_world.step(int(ALONE_SETTLE_S / hand_world.config.time_step))
        T1 = hand_world.object_poses()[0][1]
        moved = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
        from activegrasp_env.geometry import matrix_to_pose

        pos, quat = matrix_to_pose(T1 @ invert(T0) @ grasp_matrix(row))
        row = np.concatenate([pos, quat, row[7:8]])
    res = hand_world.execute_grasp_rows(np.asarray(row, dtype=np.float64)[None])
    return {"outcome": res.outcome.name.lower(), "reason": res.reason, "target_moved_m": round(moved, 4)}


def run_trial(env, selector, policy, trial, hand_worlds) -> dict:
    from policies.episode import play_episode

    wrapped = SnapshotBeforeGrasp(policy, env)
    t0 = time.perf_counter()
    ep = play_episode(env, selector, wrapped, seed=trial.seed, options={"scene": trial.scene_file, "target": trial.target})
    end = ep.end
    rec = {"trial": trial.index, "scene": trial.scene, "target": trial.target_name, "seed": trial.seed,
           "outcome": end["outcome"], "reason": end["outcome_reason"], "p_success": ep.executed_p_success,
           "views": ep.chosen_views}
    k = int(end["executed_index"])
    if k < 0:
        rec["wall_s"] = round(time.perf_counter() - t0, 2)
        return rec
    row = ep.grasps[k]
    u = env.unwrapped
    u.restore(wrapped.snapshot)  # the world as it was when the arm began the grasp
    world, scene = u.world, u.world.scene
    surf = surfaces(world, scene)
    others = np.concatenate([s[0] for i, s in enumerate(surf) if i != scene.target])
    geo = measure(row, surf[scene.target], others)
    spec = world.object_spec(scene.objects[scene.target].name, scene.objects[scene.target].scale)
    clutter, alone = scene_as_it_lies(world, scene), scene_as_it_lies(world, scene, only_target=True)
    replays = {"hand_clutter": replay(hand_worlds["40N"], clutter, row, alone=False),
               "hand_alone": replay(hand_worlds["40N"], alone, row, alone=True),
               "hand_alone_70N": replay(hand_worlds["70N"], alone, row, alone=True)}
    rec.update(grasp=[round(float(v), 6) for v in row], geometry=geo.to_dict(), mass=spec.mass,
               replays=replays)
    if rec["outcome"] == "drop":
        rec["drop_class"] = classify(geo, {k_: (v["outcome"] if v["target_moved_m"] < ALONE_MAX_MOVE else "not comparable")
                                           for k_, v in replays.items()})
    rec["wall_s"] = round(time.perf_counter() - t0, 2)
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default="paper100")
    ap.add_argument("--method", default="random+ebm-centred")
    ap.add_argument("--drops", type=int, default=50, help="stop after this many drops in --out (default 50)")
    ap.add_argument("--max-trials", type=int, default=None, help="at most this many trials in --out")
    ap.add_argument("--shard", default="0/1", metavar="K/N",
                    help="run only the trials whose index is K mod N (run N processes with K = 0 .. N-1, each with its "
                         "own --out, e.g. results/drops.K.jsonl; --drops then counts per process)")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    try:
        shard, shards = (int(v) for v in a.shard.split("/"))
        assert 0 <= shard < shards
    except (ValueError, AssertionError):
        ap.error(f"--shard must be K/N with 0 <= K < N, got {a.shard!r}")

    import gymnasium as gym
    import torch

    torch.set_num_threads(1)  # as the runner's workers (benchmarks/trial_worker.py): the same grasps as its records
    import activegrasp_env  # noqa: F401  (registers the envs)
    from activegrasp_env.config import GraspConfig
    from activegrasp_env.ids import env_id_for
    from activegrasp_env.world import World
    from benchmarks.methods import build, parse_method
    from benchmarks.protocol import load_protocol, trial_list

    proto = load_protocol(a.protocol)
    method = parse_method(a.method)
    trials = trial_list(proto)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = [json.loads(line) for line in out.read_text().splitlines() if line.strip()] if out.exists() else []
    seen = {r["trial"] for r in done}
    drops = sum(r["outcome"] == "drop" for r in done)
    kwargs = proto.env_kwargs(view_budget=method.view_budget(proto.view_budget))
    env = gym.make(env_id_for(kwargs.pop("object_set")), max_episode_steps=max(129, kwargs["view_budget"] + 1),
                   disable_env_checker=True, **kwargs)
    selector, policy = build(method)
    wc = env.unwrapped.world_config
    hand_worlds = {"40N": World(dataclasses.replace(wc, gripper="free_hand")),
                   "70N": World(dataclasses.replace(wc, gripper="free_hand", grasp=GraspConfig(
                       **{**dataclasses.asdict(wc.grasp), "close_force": FRANKA_HAND_MAX_FORCE})))}
    limit = len(trials) if a.max_trials is None else min(a.max_trials, len(trials))
    with out.open("a") as f:
        for trial in trials[:limit]:
            if drops >= a.drops:
                break
            if trial.index in seen or trial.index % shards != shard:
                continue
            rec = run_trial(env, selector, policy, trial, hand_worlds)
            f.write(json.dumps(rec) + "\n")
            f.flush()
            drops += rec["outcome"] == "drop"
            print(f"trial {trial.index}: {rec['outcome']:8s} {rec.get('drop_class', ''):24s} drops {drops}/{a.drops} "
                  f"({rec['wall_s']:.0f} s)", file=sys.stderr, flush=True)
    env.close()
    for w in hand_worlds.values():
        w.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
