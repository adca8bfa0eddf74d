"""RL training throughput: env steps per second of ``activegrasp train rl`` with 1 and 2 env workers, in one run
(``python -m benchmarks.speed.rl``).

Each setting trains a fresh agent for ``--steps`` steps (the shipped defaults otherwise: the procedural env,
10 objects, 2 initial + 2 active views, antipodal grasps, MaskablePPO rollouts of 64 steps per worker) in a
temporary run directory, and reports the steps/s of the whole ``learn`` (simulation, encoding and PPO updates;
worker start-up excluded). Repeats alternate the settings; the median is printed.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile


def main(argv: list[str] | None = None) -> int:
    from policies.rl.training import RLTrainConfig, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=256, help="steps per measurement (a multiple of 128 is exact)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--env", default="ActiveGrasp-Procedural-v0")
    a = ap.parse_args(argv)
    load = os.getloadavg()
    rates: dict[int, list[float]] = {w: [] for w in a.workers}
    for rep in range(a.repeats):
        for w in a.workers:
            cfg = dataclasses.replace(RLTrainConfig(env=a.env), steps=a.steps, workers=w, seed=rep)
            with tempfile.TemporaryDirectory() as d:
                s = train(cfg, d, progress=False)
            rates[w].append(s["steps_this_sitting"] / s["wall_s_this_sitting"])
            print(f"workers {w}, repeat {rep}: {s['steps_this_sitting']} steps in {s['wall_s_this_sitting']:.1f} s "
                  f"({rates[w][-1]:.2f} steps/s)", flush=True)
    print(f"\n{a.env}, {a.steps} steps per measurement, load average before {load[0]:.2f} / {load[1]:.2f} / "
          f"{load[2]:.2f}, {os.cpu_count()} CPUs")
    print("| env workers | steps/s (median) | runs |\n|---|---|---|")
    for w, r in rates.items():
        print(f"| {w} | {statistics.median(r):.2f} | {len(r)} |")
    if 1 in rates and len(rates) > 1:
        for w, r in rates.items():
            if w != 1:
                print(f"{w} workers / 1 worker: {statistics.median(r) / statistics.median(rates[1]):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
