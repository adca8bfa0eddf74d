"""Speed of the Gaussian map at default settings: map update per added view, Fisher of 1 and 128 candidates, peak memory.

Run: ``python -m benchmarks.map_speed [--repeats 3] [--synthetic]``

Uses real PyBullet views of a YCB scene (the paper's two initial views plus views from the candidate
sphere) when the simulated world and the YCB data are available, else synthetic ray-cast views; it
says which. Times are medians over repeats (wall clock, this process only).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

import numpy as np
import torch


def _views_from_world(n_views: int):
    from activegrasp_env.config import SceneConfig, WorldConfig
    from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses, initial_view_poses
    from activegrasp_env.world import World

    os.environ.setdefault("ACTIVEGRASP_YCB_DIR", "/work/shared/ycb")
    world = World(WorldConfig(object_set="ycb", scene=SceneConfig(num_objects=10)))
    try:
        world.reset(seed=0)
        proto = ProtocolConfig()
        centre = np.asarray(world.target_position())
        cands = candidate_view_poses(centre, proto, np.random.default_rng(0))
        poses = list(initial_view_poses(proto)) + [cands[i] for i in (5, 40, 90)]
        views = [world.render(p) for p in poses[:n_views]]
    finally:
        world.close()
    return views, cands, "real PyBullet views (YCB scene, seed 0)"


def _views_synthetic(n_views: int):
    from activegrasp_env.types import CameraIntrinsics
    from policies.gsmap.synthetic import orbit_poses, render_scene

    k = CameraIntrinsics.from_fov(256, 256, 60.0)
    views = [render_scene(p, k) for p in orbit_poses(n_views)]
    from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses

    cands = candidate_view_poses(np.array([0.0, 0.0, 0.04]), ProtocolConfig(), np.random.default_rng(0))
    return views, cands, "synthetic ray-cast views (analytic spheres on a table)"


def _fmt(ts: list[float]) -> str:
    return f"{statistics.median(ts):7.3f} s  (median of {len(ts)}; min {min(ts):.3f}, max {max(ts):.3f})"


def main(argv: list[str] | None = None) -> None:
    """Run the map benchmark and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="repeats of every measurement")
    ap.add_argument("--views", type=int, default=5, help="views added to the map")
    ap.add_argument("--synthetic", action="store_true", help="use synthetic views even if the world is available")
    args = ap.parse_args(argv)

    from policies.gsmap.config import MapConfig
    from policies.gsmap.fisher import candidate_fisher
    from policies.gsmap.train import GaussianMapper

    src = None
    if not args.synthetic:
        try:
            views, cands, src = _views_from_world(args.views)
        except Exception as e:  # noqa: BLE001 - fall back and say why
            print(f"world unavailable ({type(e).__name__}: {e}); using synthetic views")
    if src is None:
        views, cands, src = _views_synthetic(args.views)
    cfg = MapConfig()
    print(f"input: {src}, {len(views)} views at {views[0].intrinsics.width}x{views[0].intrinsics.height}")
    print(
        f"defaults: train_width {cfg.train.train_width}, steps/view {cfg.train.steps_per_view}, max Gaussians "
        f"{cfg.train.max_gaussians}, candidate_width {cfg.fisher.candidate_width}, threads {cfg.train.num_threads} "
        f"(torch {torch.__version__}, {os.cpu_count()} CPUs, load avg {os.getloadavg()[0]:.2f})"
    )
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    per_view: list[float] = []
    first: list[float] = []
    mapper = None
    for _ in range(args.repeats):
        mapper = GaussianMapper(cfg)
        st = [mapper.add_view(v) for v in views]
        first.append(st[0].seconds)
        per_view += [s.seconds for s in st[1:]]
    assert mapper is not None
    print(f"map update, first view        : {_fmt(first)}")
    print(f"map update, each later view   : {_fmt(per_view)}   -> N = {len(mapper.map)} Gaussians")
    g = mapper.map.detach()
    k = views[0].intrinsics
    import dataclasses

    cfg_all = dataclasses.replace(cfg.fisher, all_params=True)
    t1, t128, tall = [], [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        candidate_fisher(g, cands[:1], k, cfg.fisher)
        t1.append(time.perf_counter() - t)
        t = time.perf_counter()
        f = candidate_fisher(g, cands, k, cfg.fisher)
        t128.append(time.perf_counter() - t)
        t = time.perf_counter()
        candidate_fisher(g, cands, k, cfg_all)
        tall.append(time.perf_counter() - t)
    print(f"Fisher (means), 1 candidate   : {_fmt(t1)}")
    print(f"Fisher (means), {len(cands)} candidates: {_fmt(t128)}   -> {tuple(f['means'].shape)}")
    print(f"Fisher (all params), {len(cands)}  : {_fmt(tall)}")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    try:
        import psutil

        cur = psutil.Process().memory_info().rss / 2**20
    except ImportError:  # pragma: no cover
        cur = float("nan")
    print(f"peak RSS: {rss:.0f} MiB (before mapping {rss0:.0f} MiB; current {cur:.0f} MiB)")


if __name__ == "__main__":
    main()
