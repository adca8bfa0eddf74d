"""Cost of one grasp-model evaluation by network size (``python -m benchmarks.speed.energy_eval``).

One evaluation is what the Langevin sampler repeats 45 times per decision: E_S and its twist gradient for
512 grasps against a scene of 1024 points, the scene encoded once beforehand (under ``no_grad``, the compiled
pooling path). Networks are built with random weights (the cost does not depend on them); each size is timed
``--repeats`` times after two warm-up calls, median in milliseconds, on each of ``--threads``. Sizes are
``CHANNELS/HIDDEN`` pairs (the shipped network is 32/128).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time


def time_evaluation(channels: int, hidden: int, threads: int, repeats: int, grasps: int = 512) -> float:
    """Median seconds of one energy + gradient evaluation for ``grasps`` grasps (torch's thread count restored)."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        evaluate = _one_evaluation(channels, hidden, grasps)
        times = []
        for i in range(repeats + 2):
            t = time.perf_counter()
            evaluate()
            if i >= 2:  # two warm-up calls
                times.append(time.perf_counter() - t)
        return statistics.median(times)
    finally:
        torch.set_num_threads(old)


def _one_evaluation(channels: int, hidden: int, grasps: int):
    """A closure running one evaluation of a random network of that size on a fixed random scene."""
    import torch

    from policies.grasping.ebm.model import GraspEnergyModel
    from policies.grasping.ebm.network import NetworkConfig
    from policies.grasping.ebm.sampler import SamplerConfig, initial_grasps

    g = torch.Generator().manual_seed(0)
    pts = torch.randn(1, 1024, 4, generator=g) * 0.05
    pts[..., 3] = (torch.arange(1024) < 512).float()
    torch.manual_seed(0)
    model = GraspEnergyModel(NetworkConfig(channels=channels, hidden=hidden)).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    with torch.no_grad():
        scene = model.encode(pts)
    T = initial_grasps(pts, grasps, SamplerConfig(), g)
    w = torch.full((1, grasps), 0.08)
    return lambda: model.energy_and_grad(scene, T, w, 0.1)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["32/128", "32/64", "16/64", "16/32"], help="CHANNELS/HIDDEN pairs")
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--repeats", type=int, default=10)
    a = ap.parse_args(argv)
    sizes = []
    for s in a.sizes:
        try:
            c, h = (int(x) for x in s.split("/"))
        except ValueError:
            raise SystemExit(f"--sizes {s!r}: expected CHANNELS/HIDDEN, e.g. 32/128") from None
        sizes.append((c, h))
    print(f"one evaluation (E_S and its gradient, 512 grasps, 1024 points), median of {a.repeats}; load average "
          f"{os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs\n")
    print("| network (channels / hidden) | " + " | ".join(f"{t} thread{'s' * (t > 1)} (ms)" for t in a.threads)
          + " | x 45 evaluations, last column (s) |")
    print("|---|" + "---|" * (len(a.threads) + 1))
    for c, h in sizes:
        ms = [1000 * time_evaluation(c, h, t, a.repeats) for t in a.threads]
        print(f"| {c} / {h} | " + " | ".join(f"{m:.1f}" for m in ms) + f" | {45 * ms[-1] / 1000:.2f} |")


if __name__ == "__main__":
    main()
