"""Evaluation of grasp energy models on the held-out YCB test split (``python -m experiments.ebm_eval``).

For each checkpoint (the shipped model and any ablation runs given with ``--models``) it prints a table laid
out like the paper's Tab. 3:

* **AP** of p_S over the split's labelled grasps (success vs not), and **ECE** (15 equal-width bins, each
  bin's mean confidence against its accuracy, weighted by the bin's share of grasps);
* **accuracy / recall distances** between Langevin samples and the scene's labelled successful grasps:
  accuracy = for each of the ``--top`` best samples the distance to the nearest ground-truth success,
  recall = for each ground-truth success the distance to the nearest sample; translation (cm) and rotation
  (degrees, the parallel-jaw symmetry about the approach folded in), medians over scenes;
* **ECE(Bullet)** and **SR**: the ranked samples of each held-out scene are executed by the Franka arm in
  the simulator; the p_S of the executed row against its outcome.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from policies.grasping.distances import grasp_distances
from policies.grasping.ebm.calibration import average_precision, ece


def main(argv: list[str] | None = None) -> int:
    from policies.grasping.dataset import GraspDataset
    from policies.grasping.ebm.policy import DEFAULT_CHECKPOINT, EBMGraspPolicy, load_model
    from policies.grasping.ebm.sampler import SamplerConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/grasps/ycb_test", help="a YCB test-split dataset")
    ap.add_argument("--models", nargs="*", default=[str(DEFAULT_CHECKPOINT)], help="checkpoints (name=path or path)")
    ap.add_argument("--scenes", type=int, default=50, help="test scenes used (first N)")
    ap.add_argument("--bullet-scenes", type=int, default=30, help="scenes executed in the simulator for ECE(Bullet)")
    ap.add_argument("--top", type=int, default=16)
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads of the sampler (default: torch's)")
    ap.add_argument("--val", default=None, help="also score the val split (held-out objects) of this training dataset")
    ap.add_argument("--out", default=None, help="write the table as JSON here too")
    ap.add_argument("--from-json", nargs="+", default=None,
                    help="only print the table of earlier --out files (their rows in the order given)")
    args = ap.parse_args(argv)
    if args.from_json:
        print(table([row for f in args.from_json for row in json.loads(Path(f).read_text())]))
        return 0
    ds = GraspDataset(args.data, "test")
    n = min(args.scenes, len(ds))
    rows = []
    for spec in args.models:
        name, _, path = spec.rpartition("=")
        name = name or Path(path).parent.name or Path(path).stem
        policy = EBMGraspPolicy(load_model(path), SamplerConfig(), threads=args.threads)
        t0 = time.perf_counter()
        scores, labels, acc_t, acc_r, rec_t, rec_r = [], [], [], [], [], []
        for i in range(n):
            it = ds[i]
            pts, g, succ = it["points"].numpy(), it["grasps"].numpy(), it["success"].numpy()
            scores.append(policy.score(pts, g))
            labels.append(succ)
            if succ.any():
                sampled, _ = policy.from_points(pts, args.top, seed=i)
                sampled = sampled[np.isfinite(sampled[:, 0])]
                t, r = grasp_distances(sampled, g[succ].astype(np.float64))
                acc_t.append(np.median(t.min(1)))
                acc_r.append(np.median(r.min(1)))
                rec_t.append(np.median(t.min(0)))
                rec_r.append(np.median(r.min(0)))
        s, y = np.concatenate(scores), np.concatenate(labels)
        row = {"model": name, "AP": average_precision(s, y), "ECE": ece(s, y),
               "acc_t_cm": 100 * float(np.median(acc_t)), "acc_r_deg": float(np.degrees(np.median(acc_r))),
               "rec_t_cm": 100 * float(np.median(rec_t)), "rec_r_deg": float(np.degrees(np.median(rec_r))),
               "grasps": int(len(s)), "scenes": n}
        if args.val:
            vs, vy = [], []
            val = GraspDataset(args.val, "val")
            for i in range(len(val)):
                it = val[i]
                vs.append(policy.score(it["points"].numpy(), it["grasps"].numpy()))
                vy.append(it["success"].numpy())
            vs, vy = np.concatenate(vs), np.concatenate(vy)
            row.update(val_AP=average_precision(vs, vy), val_ECE=ece(vs, vy), val_grasps=int(len(vs)))
        row.update(_bullet(policy, ds, args.bullet_scenes, args.top))
        row["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append(row)
        print(json.dumps(row))
    print("\n" + table(rows))
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


BULLET_OUTCOMES = ("success", "drop", "fail", "invalid")
"""The env's outcome classes counted over the ECE(Bullet) trials."""


def _bullet_cells(r: dict) -> str:
    """'ECE(Bullet) (executed grasps) | SR (trials) | S / D / F / I' of a row; '-' where not measured."""
    if not r.get("trials"):
        return "- | - | -"
    e = r["ece_bullet"]
    ece_cell = f"{e:.3f}" if np.isfinite(e) else "-"
    if "executed" in r:
        ece_cell += f" ({r['executed']})"
    counts = r.get("outcomes")
    sdfi = " / ".join(str(counts.get(k, 0)) for k in BULLET_OUTCOMES) if counts else "-"
    return f"{ece_cell} | {r['sr_bullet']:.2f} ({r['trials']}) | {sdfi}"


def table(rows: list[dict]) -> str:
    """The Markdown table (the paper's Tab. 3 layout, plus the val split's AP / ECE when measured)."""
    val = any("val_AP" in r for r in rows)
    head = ("| model | AP | ECE | acc. t (cm) | acc. r (deg) | rec. t (cm) | rec. r (deg) | ECE(Bullet) (executed) "
            "| SR (Bullet) | S / D / F / I |")
    head += " val AP | val ECE |" if val else ""
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        bullet = _bullet_cells(r)
        line = (f"| {r['model']} | {r['AP']:.3f} | {r['ECE']:.3f} | {r['acc_t_cm']:.2f} | {r['acc_r_deg']:.1f} | "
                f"{r['rec_t_cm']:.2f} | {r['rec_r_deg']:.1f} | {bullet} |")
        if val:
            line += f" {r['val_AP']:.3f} | {r['val_ECE']:.3f} |" if "val_AP" in r else " - | - |"
        out.append(line)
    return "\n".join(out)


def _bullet(policy, ds, n: int, top: int) -> dict:
    """ECE(Bullet): execute the ranked samples of ``n`` test scenes with the arm; p_S of the executed row vs outcome."""
    if n <= 0:
        return {"ece_bullet": float("nan"), "sr_bullet": float("nan"), "trials": 0}
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.scene import Scene
    from activegrasp_env.world import World

    world = World(WorldConfig(object_set="ycb", gripper="arm"))
    conf, executed_ok, success, outcomes = [], [], [], []
    try:
        for i in range(min(n, len(ds))):
            it = ds[i]
            rows, p = policy.from_points(it["points"].numpy(), top, seed=1000 + i)
            world.load_scene(Scene.from_dict(json.loads(it["scene_json"])))
            r = world.execute_grasps(rows)
            success.append(r.outcome.name == "SUCCESS")
            outcomes.append(r.outcome.name.lower())
            if r.executed_index is not None:  # every row rejected by the planner: Invalid, no confidence to judge
                conf.append(p[r.executed_index])
                executed_ok.append(success[-1])
    finally:
        world.close()
    return {"ece_bullet": ece(np.array(conf), np.array(executed_ok)) if conf else float("nan"),
            "sr_bullet": float(np.mean(success)) if success else float("nan"), "trials": len(success),
            "executed": len(conf), "outcomes": {k: outcomes.count(k) for k in BULLET_OUTCOMES}}


if __name__ == "__main__":
    raise SystemExit(main())
