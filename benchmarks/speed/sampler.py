"""Langevin sampler settings: decision time against sample quality, in one run (``python -m benchmarks.speed.sampler``).

For each setting (noise levels x steps per level + refinement steps) it samples 512 grasps on the first
``--scenes`` scenes of a held-out dataset and prints the median decision time (encode + Langevin + rank, on
``--threads`` threads) with three quality figures of the ``--top`` best-ranked samples:

* mean p_S the model gives them (the ranking the policy acts on);
* accuracy distance: translation (cm) / rotation (deg) to the nearest labelled successful grasp (median);
* share of them within 2 cm and 30 deg of a labelled success.

The shipped default is the fastest setting whose quality matches the longest schedule's.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

SETTINGS = [(20, 2, 5), (16, 2, 4), (12, 2, 4), (10, 2, 3), (8, 2, 3), (12, 1, 4)]


def main(argv: list[str] | None = None) -> int:
    import torch

    from policies.grasping.distances import grasp_distances
    from policies.grasping.dataset import GraspDataset
    from policies.grasping.ebm.policy import DEFAULT_CHECKPOINT, EBMGraspPolicy, load_model
    from policies.grasping.ebm.sampler import SamplerConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(DEFAULT_CHECKPOINT))
    ap.add_argument("--data", default="data/grasps/ycb_test")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--top", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    model = load_model(a.model)
    ds = GraspDataset(a.data, "test")
    items = [ds[i] for i in range(min(a.scenes, len(ds)))]
    items = [it for it in items if it["success"].any()]
    print(f"model {a.model}, {len(items)} scenes with labelled successes, top {a.top} of 512, {a.threads} threads")
    print("| levels x steps + refine | model evaluations | decision s (median) | mean p_S (top) | acc. t (cm) | acc. r (deg) | within 2 cm & 30 deg |")
    print("|---|---|---|---|---|---|---|")
    for levels, steps, refine in SETTINGS:
        pol = EBMGraspPolicy(model, SamplerConfig(levels=levels, steps_per_level=steps, refine_steps=refine))
        times, ps, at, ar, near = [], [], [], [], []
        for i, it in enumerate(items):
            pts, g, succ = it["points"].numpy(), it["grasps"].numpy(), it["success"].numpy()
            t0 = time.perf_counter()
            rows, p = pol.from_points(pts, a.top, seed=i)
            times.append(time.perf_counter() - t0)
            ok = np.isfinite(rows[:, 0])
            t, r = grasp_distances(rows[ok], g[succ].astype(np.float64))
            ps.append(np.nanmean(p))
            at.append(np.median(t.min(1)))
            ar.append(np.median(r.min(1)))
            near.append(np.mean(((t < 0.02) & (r < np.radians(30))).any(1)))
        print(f"| {levels} x {steps} + {refine} | {levels * steps + refine} | {np.median(times):.2f} | {np.mean(ps):.3f} | "
              f"{100 * np.median(at):.2f} | {np.degrees(np.median(ar)):.1f} | {np.mean(near):.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
