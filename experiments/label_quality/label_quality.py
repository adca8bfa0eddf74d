"""Speed and trustworthiness of the grasp labels (``python -m experiments.label_quality``).

On the same seeded training scenes and candidates, it prints:

1. **Speed**: labelled grasps per second of the fast and the full executor on one core (and of the
   whole per-scene pipeline: scene, views, inputs, SDF, labels).
2. **Fast vs full**: how often the fast executor's label is the full sequence's.
3. **Label noise**: labels re-run from perturbed start states (every object moved by N(0, ``--jitter-mm``)
   and turned by N(0, ``--jitter-deg``) about z, then settled) against the unperturbed ones.
4. **Hand vs arm**: the same candidates executed by the whole Franka arm (the benchmark's executor) in the
   same scene, on the rows the arm's planner accepts.
"""
from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np


def _scenes(world, n: int, seed: int, cfg):
    from activegrasp_env.grasp_data.generate import scene_seeds
    from activegrasp_env.grasp_data.scene_record import make_scene_record

    for i in range(n):
        t = time.perf_counter()
        rec = make_scene_record(world, *scene_seeds(seed, i), cfg)
        yield rec, time.perf_counter() - t


def _jittered(scene, rng, mm: float, deg: float):
    from activegrasp_env.scene import Scene, SceneObject

    objs = []
    for o in scene.objects:
        pos = np.array(o.position) + np.r_[rng.normal(scale=mm / 1000.0, size=2), 0.002]
        a = np.radians(rng.normal(scale=deg)) / 2
        qz = np.array([0.0, 0.0, np.sin(a), np.cos(a)])
        x1, y1, z1, w1 = qz
        x2, y2, z2, w2 = o.orientation
        q = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
             w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2]
        objs.append(SceneObject(o.name, o.scale, tuple(map(float, pos)), tuple(map(float, q))))
    return Scene(scene.object_set, tuple(objs), scene.target, scene.seed, dict(scene.meta))


def main(argv: list[str] | None = None) -> int:
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.grasp_data.labelling import LabelConfig, Labeller, agreement
    from activegrasp_env.grasp_data.scene_record import DataConfig
    from activegrasp_env.scene import Scene
    from activegrasp_env.scene_generation import settle
    from activegrasp_env.world import World

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--object-set", default="training")
    ap.add_argument("--jitter-mm", type=float, default=1.0)
    ap.add_argument("--jitter-deg", type=float, default=1.0)
    ap.add_argument("--arm-rows", type=int, default=16, help="executed candidates per scene tried with the arm")
    args = ap.parse_args(argv)

    cfg = DataConfig(object_set=args.object_set)
    hand = World(WorldConfig(object_set=args.object_set, gripper="free_hand"))
    arm = World(WorldConfig(object_set=args.object_set, gripper="arm"))
    rng = np.random.default_rng(args.seed)
    pipeline, t_fast, t_full, n_lab = [], 0.0, 0.0, 0
    fast_all, full_all, base_all, jit_all, hand_arm = [], [], [], [], []
    arm_outcomes = Counter()
    for rec, secs in _scenes(hand, args.scenes, args.seed, cfg):
        pipeline.append(len(rec.grasps) / secs)
        scene = Scene.from_dict(json.loads(rec.scene_json))
        rows = rec.grasps.astype(np.float64)
        hand.load_scene(scene)
        lab = Labeller(hand, LabelConfig(mode="full"))
        t = time.perf_counter()
        full = lab.label_all(rows)
        t_full += time.perf_counter() - t
        hand.load_scene(scene)
        lab = Labeller(hand, LabelConfig())
        t = time.perf_counter()
        fast = lab.label_all(rows)
        t_fast += time.perf_counter() - t
        n_lab += len(rows)
        fast_all += fast
        full_all += full
        executed = [i for i, f in enumerate(full) if f.reason not in ("collision", "invalid_row")]
        # label noise: perturbed start states
        hand.load_scene(_jittered(scene, rng, args.jitter_mm, args.jitter_deg))
        settle(hand, hand.body_ids)
        jit = Labeller(hand, LabelConfig(mode="full")).label_all(rows[executed])
        base_all += [full[i] for i in executed]
        jit_all += jit
        # hand vs arm
        for i in executed[: args.arm_rows]:
            arm.load_scene(scene)
            r = arm.execute_grasps(rows[i][None])
            arm_outcomes[r.outcome.name.lower() if r.executed_index is not None else "rejected by the arm planner"] += 1
            if r.executed_index is not None and "deviated" not in r.reason:
                hand_arm.append((full[i].success, r.outcome.name == "SUCCESS"))
        print(f"scene {rec.seed}: {rec.target_name}, {len(rows)} grasps, {sum(f.success for f in full)} successes")
    a = agreement(full_all, fast_all)
    b = agreement(base_all, jit_all)
    print(f"\npipeline (scene + views + inputs + SDF + fast labels): median {np.median(pipeline):.1f} stored grasps/s on one core")
    print(f"labels per second on one core: fast {n_lab / t_fast:.1f}, full {n_lab / t_full:.1f} (ratio {t_full / t_fast:.1f}x), over {n_lab} stored grasps")
    print(f"fast vs full: success label agreement {a['success_agreement']:.3f}, reason agreement {a['reason_agreement']:.3f} "
          f"(successes: full {a['success_a']}, fast {a['success_b']})")
    print(f"label noise (objects moved N(0, {args.jitter_mm} mm), turned N(0, {args.jitter_deg} deg), settled; full executor): "
          f"success agreement {b['success_agreement']:.3f} over {b['n']} executed grasps")
    if hand_arm:
        ag = np.mean([h == m for h, m in hand_arm])
        print(f"hand vs arm: success agreement {ag:.3f} over {len(hand_arm)} grasps the arm executed "
              f"(hand successes {sum(h for h, _ in hand_arm)}, arm successes {sum(m for _, m in hand_arm)})")
    print("arm outcomes on executed hand candidates:", dict(arm_outcomes))
    hand.close()
    arm.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
