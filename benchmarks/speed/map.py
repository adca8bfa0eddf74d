"""Speed and fidelity of the Gaussian map: compiled kernel vs PyTorch reference, ranking fidelity, map update.

Run: ``python -m benchmarks.speed.map [--repeats 3] [--scenes 0000,0001,0002] [--sizes 1000,2500,5000,10000]``

Needs the simulated world and the YCB data ($ACTIVEGRASP_YCB_DIR, default /work/shared/ycb); views are
real PyBullet renders of the fixed scene files in ``assets/scenes/ycb``. Prints, in one run:

1. Kernel vs reference, side by side (ratio), on real maps of 1k / 2.5k / 5k / 10k Gaussians (evenly
   subsampled from one 10k map of scene 0000) at the default resolutions: the Fisher of 128 candidates
   plus H_D of the 4 taken views, and the forward + backward of one training step.
2. Ranking fidelity of the default candidate resolution against the 128 px reference (Spearman, same
   best view, top-5 overlap) for the FisherRF score and the grasp-weighted ActiveGrasp score.
3. Map update time per view and the held-out quality (target depth error, semantic IoU, PSNR).
4. Peak memory.

Times are wall clock of this process (medians over repeats); the 2-core machine is shared, so the load
average is printed with every section.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from activegrasp_assets import asset_path

SCENE_DIR = asset_path("scenes", "ycb")


def _load() -> str:
    return f"load avg {os.getloadavg()[0]:.2f}"


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class PeakRSS:
    """Peak resident memory of this process during a ``with`` block (sampled every 2 ms by a thread)."""

    def __enter__(self):
        import threading

        import psutil

        self._proc = psutil.Process()
        self.start = self.peak = self._proc.memory_info().rss / 2**20
        self._stop = threading.Event()

        def sample():
            while not self._stop.is_set():
                self.peak = max(self.peak, self._proc.memory_info().rss / 2**20)
                self._stop.wait(0.002)

        self._t = threading.Thread(target=sample, daemon=True)
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, self._proc.memory_info().rss / 2**20)


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


class SceneViews:
    """Real views of one fixed scene: the protocol's initial views, candidates, and a ring around the target."""

    def __init__(self, world, name: str, extra: tuple[int, ...] = (5, 40, 90, 20, 60, 110)):
        from activegrasp_env.geometry import look_at
        from activegrasp_env.protocol import ProtocolConfig, candidate_view_poses, initial_view_poses
        from activegrasp_env.scene import Scene

        world.load_scene(Scene.load(SCENE_DIR / f"{name}.json"))
        proto = ProtocolConfig()
        c = np.asarray(world.target_position(), dtype=np.float64)
        self.name = name
        self.candidates = candidate_view_poses(c, proto, np.random.default_rng(0))
        self.initial = [world.render(p) for p in initial_view_poses(proto)]
        self.extra = [world.render(self.candidates[i]) for i in extra]
        self.ring = [world.render(look_at(c + np.array([0.35 * np.cos(a), 0.35 * np.sin(a), 0.30]), c))
                     for a in np.linspace(0.0, 2 * np.pi, 7)[:-1][:4]]
        self.held_out = world.render(look_at(c + np.array([0.35 * np.cos(0.5), 0.35 * np.sin(0.5), 0.32]), c))


def _subsample(gmap, n: int):
    idx = torch.linspace(0, len(gmap) - 1, min(n, len(gmap))).round().long()
    return gmap.select(idx)


def speed_table(sv: SceneViews, sizes: list[int], repeats: int, ref_repeats: int) -> None:
    """Section 1: the kernel and the reference side by side on real maps of several sizes."""
    from policies.perception.gaussian_map.config import MapConfig, RenderConfig, TrainConfig
    from policies.perception.gaussian_map.fisher import candidate_fisher, training_precision
    from activegrasp_env.threads import torch_threads
    from policies.perception.gaussian_map.train import GaussianMapper

    cfg = MapConfig(train=TrainConfig(max_gaussians=max(sizes)))
    big = GaussianMapper(cfg)
    for v in sv.initial + sv.extra + sv.ring:
        big.add_view(v)
    taken = big.taken_views[:4]
    k = sv.initial[0].intrinsics
    fc, tc = cfg.fisher, cfg.train
    print(f"\n1. kernel vs reference: real map of scene {sv.name} ({len(big.map)} Gaussians from {len(big.views)} views), "
          f"evenly subsampled; Fisher = 128 candidates at {fc.candidate_width} px + H_D of 4 views at "
          f"{fc.precision_width} px (all parameters); train step = forward + loss + backward at {tc.train_width} px "
          f"({_load()}; kernel: median of {repeats}, reference: median of {ref_repeats})")
    print(f"   {'N':>6} | {'Fisher ref':>10} {'kernel':>8} {'ratio':>6} | {'step ref':>9} {'kernel':>8} {'ratio':>6} | "
          f"peak memory growth during the Fisher calls: ref / kernel")
    for n in sizes:
        g = _subsample(big.map.detach(), n)
        row = {}
        for be, reps in (("numba", repeats), ("torch", ref_repeats)):
            rc = RenderConfig(backend=be)
            fisher = lambda: (candidate_fisher(g, sv.candidates, k, fc, rc), training_precision(g, taken, fc, rc))  # noqa: E731
            m = GaussianMapper(dataclasses.replace(cfg, render=rc))
            m.map = g.detach().requires_grad_(True)
            m.views = big.views

            def step():
                for p in m.map.params().values():
                    p.grad = None
                m._loss(m.views[-1]).backward()

            with torch_threads(tc.num_threads, tc.deterministic):  # as in GaussianMapper.add_view
                t_step = _median_time(step, 3)
            if be == "numba":
                fisher()  # one call outside the timing (allocator, caches)
            with PeakRSS() as mem:
                t_fisher = _median_time(fisher, reps)
            row[be] = (t_fisher, t_step, mem.peak - mem.start)
        (fk, sk, mk), (fr, sr, mr) = row["numba"], row["torch"]
        print(f"   {len(g):>6} | {fr:>9.2f}s {fk:>7.2f}s {fr / fk:>5.1f}x | {sr:>8.3f}s {sk:>7.3f}s {sr / sk:>5.1f}x | "
              f"+{mr:.0f} / +{mk:.0f} MiB")


def fidelity_table(views: list[SceneViews], width: int) -> None:
    """Section 2: ranking fidelity of the default candidate width against 128 px."""
    from policies.perception.gaussian_map.fidelity import ranking_fidelity
    from policies.perception.gaussian_map.train import GaussianMapper

    print(f"\n2. ranking fidelity of {width} px candidates vs the 128 px reference (128 candidates; map of the 2 initial "
          f"+ 2 candidate views; Spearman / same best view / top-5 overlap; {_load()})")
    for sv in views:
        m = GaussianMapper()
        for v in sv.initial + sv.extra[:2]:
            m.add_view(v)
        t = time.perf_counter()
        r = ranking_fidelity(m.map.detach(), m.taken_views, sv.candidates, sv.initial[0].intrinsics, width)
        f, gr = r["fisherrf"], r["grasp"]
        print(f"   scene {sv.name} (N {len(m.map)}): FisherRF {f.spearman:.3f} / {'yes' if f.same_best else 'no'} / "
              f"{f.top5}   grasp-weighted {gr.spearman:.3f} / {'yes' if gr.same_best else 'no'} / {gr.top5}   "
              f"({time.perf_counter() - t:.0f} s)")


def update_table(views: list[SceneViews], steps: list[int | None]) -> None:
    """Section 3: map update time per view and held-out quality (4 ring views around the target)."""
    from policies.perception.gaussian_map.config import MapConfig, TrainConfig
    from policies.perception.gaussian_map.metrics import evaluate_view
    from policies.perception.gaussian_map.train import GaussianMapper

    d = MapConfig().train.steps_per_view
    print(f"\n3. map update: 4 views 60 deg apart around the target, held-out view between them (256 px); "
          f"time per later view, held-out target depth error / semantic IoU / PSNR ({_load()})")
    for st in steps:
        n_steps = d if st is None else st
        for sv in views:
            m = GaussianMapper(MapConfig(train=TrainConfig(steps_per_view=n_steps)))
            stats = [m.add_view(v) for v in sv.ring]
            e = evaluate_view(m.map, sv.held_out)
            per = statistics.median([s.seconds for s in stats[1:]])
            print(f"   {n_steps:>4} steps{' (default)' if st is None else '          '} scene {sv.name}: "
                  f"{per:.2f} s/view (first {stats[0].seconds:.2f}), depth {1000 * e['depth_median_abs_err_target']:.1f} mm, "
                  f"IoU {e['semantic_iou']:.3f}, PSNR {e['psnr']:.2f} dB, N {len(m.map)}")


def main(argv: list[str] | None = None) -> None:
    """Run the map benchmark and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="repeats of every kernel measurement")
    ap.add_argument("--ref-repeats", type=int, default=1, help="repeats of every reference measurement")
    ap.add_argument("--scenes", default="0000,0001,0002", help="fixed YCB scene files for sections 2 and 3")
    ap.add_argument("--sizes", default="1000,2500,5000,10000", help="map sizes of section 1")
    ap.add_argument("--steps", default="", help="extra steps_per_view values for section 3 (comma separated)")
    ap.add_argument("--only", default="1234", help="which sections to run")
    args = ap.parse_args(argv)

    os.environ.setdefault("ACTIVEGRASP_YCB_DIR", "/work/shared/ycb")
    from activegrasp_env.config import WorldConfig
    from activegrasp_env.world import World

    from policies.perception.gaussian_map import raster_numba
    from policies.perception.gaussian_map.config import MapConfig

    rss0 = _rss_mib()
    t = time.perf_counter()
    warm = raster_numba.warm_up()
    cfg = MapConfig()
    print(f"kernel warm-up (once per process): {warm:.2f} s; defaults: backend {cfg.render.backend}, train_width "
          f"{cfg.train.train_width}, steps/view {cfg.train.steps_per_view}, max Gaussians {cfg.train.max_gaussians}, "
          f"candidate_width {cfg.fisher.candidate_width}, precision_width {cfg.fisher.precision_width}; torch "
          f"{torch.__version__}, {os.cpu_count()} CPUs, numba threads {raster_numba.numba.get_num_threads()} "
          f"({raster_numba.numba.threading_layer()})")
    world = World(WorldConfig(object_set="ycb", object_set_kwargs={"root": os.environ["ACTIVEGRASP_YCB_DIR"]}))
    try:
        names = [s.strip() for s in args.scenes.split(",") if s.strip()]
        views = [SceneViews(world, s) for s in names]
    finally:
        world.close()
    print(f"views: real PyBullet renders of fixed scenes {names} ({time.perf_counter() - t:.0f} s)")
    if "1" in args.only:
        speed_table(views[0], [int(s) for s in args.sizes.split(",")], args.repeats, args.ref_repeats)
    if "2" in args.only:
        fidelity_table(views, cfg.fisher.candidate_width)
    if "3" in args.only:
        update_table(views, [None] + [int(s) for s in args.steps.split(",") if s.strip()])
    print(f"\n4. peak RSS of the whole process: {_rss_mib():.0f} MiB (at start {rss0:.0f} MiB)")


if __name__ == "__main__":
    main()
