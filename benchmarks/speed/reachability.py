"""Reachable fraction of the 128 candidate views on the fixed scene files, camera roll fixed vs free.

For each fixed scene the env takes its two initial views (as in a trial); the candidates are then drawn
around the estimated centroid and planned twice from the same arm configuration: with the roll that
``look_at`` fixes, and with the roll about the optical axis free (``MotionConfig.view_roll_samples``).
Prints a row per scene, the totals and the median planning time of each.

Run: ``python -m benchmarks.speed.reachability [--object-set ycb|procedural|both]``
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from activegrasp_assets import asset_path

import activegrasp_env  # noqa: F401  (registers the env ids)
from activegrasp_env.ids import env_id_for
from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses

SCENES = asset_path("scenes")


def scene_rows(object_set: str) -> list[tuple[str, int, int, float, float]]:
    """(scene, reachable with fixed roll, with free roll, seconds fixed, seconds free) per fixed scene file."""
    env_id = env_id_for(object_set)
    env = gym.make(env_id).unwrapped
    rows = []
    try:
        for path in sorted((SCENES / object_set).glob("[0-9]*.json")):
            _, info = env.reset(seed=0, options={"scene": path})
            cands = candidate_view_poses(np.asarray(info["centroid_estimate"]), ProtocolConfig(), np.random.default_rng(0))
            t0 = time.perf_counter()
            fixed = env.world.plan_views(cands, free_roll=False)
            t1 = time.perf_counter()
            free = env.world.plan_views(cands, free_roll=True)
            t2 = time.perf_counter()
            rows.append((path.stem, int(fixed.reachable.sum()), int(free.reachable.sum()), t1 - t0, t2 - t1))
    finally:
        env.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    """Print the reachability table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object-set", default="both", choices=["ycb", "procedural", "both"])
    a = ap.parse_args(argv)
    sets = ["procedural", "ycb"] if a.object_set == "both" else [a.object_set]
    k = ProtocolConfig().num_candidates
    for s in sets:
        rows = scene_rows(s)
        print(f"\n{s}: reachable candidates of {k} per fixed scene (roll fixed -> roll free)")
        for name, f, r, _, _ in rows:
            print(f"  {name}: {f:4d} -> {r:4d}")
        nf, nr = sum(r[1] for r in rows), sum(r[2] for r in rows)
        n = k * len(rows)
        print(f"  total: {nf / n:.1%} -> {nr / n:.1%} reachable ({nf} -> {nr} of {n})")
        print(
            f"  plan_views median: {statistics.median(r[3] for r in rows):.2f} s fixed, "
            f"{statistics.median(r[4] for r in rows):.2f} s free"
        )


if __name__ == "__main__":
    main()
