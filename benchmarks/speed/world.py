"""Speed of the simulated world on this machine: prints median times and memory growth.

Run: ``python -m benchmarks.speed.world [--object-set ycb] [--repeats 5] [--resets 200]``
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import psutil

from activegrasp_env.config import CameraConfig, WorldConfig
from activegrasp_env.geometry import look_at, matrix_to_quat
from activegrasp_env.types import Grasp
from activegrasp_env.world import World


def _median(ts: list[float]) -> str:
    return f"{statistics.median(ts) * 1000:8.1f} ms  (n={len(ts)}, min {min(ts) * 1000:.1f}, max {max(ts) * 1000:.1f})"


def _top_down(world: World) -> Grasp:
    """A top-down grasp at the target's observed top, closing across its narrow side (observations only)."""
    c = world.target_position()
    v = world.render(look_at(c + np.array([0.0, 0.0, 0.45]), c, up=(1.0, 0.0, 0.0)))
    pts = v.points_world(v.target_mask)
    _, vecs = np.linalg.eigh(np.cov((pts[:, :2] - pts[:, :2].mean(0)).T))
    y = np.array([*vecs[:, 0], 0.0])
    z = np.array([0.0, 0.0, -1.0])
    R = np.stack([np.cross(y, z), y, z], axis=1)
    return Grasp(np.array([*pts[:, :2].mean(0), pts[:, 2].max() - 0.025]), matrix_to_quat(R), 0.08)


def main(argv: list[str] | None = None) -> None:
    """Run the world benchmark and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object-set", default="procedural", choices=["procedural", "ycb"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--resets", type=int, default=200, help="scene resets for the memory-growth figure")
    a = ap.parse_args(argv)
    proc = psutil.Process(os.getpid())
    cfg = WorldConfig(object_set=a.object_set)
    print(f"world benchmark: object set {a.object_set}, {os.cpu_count()} CPUs, time step {cfg.time_step:.5f} s")

    world = World(cfg)
    gen, scenes = [], []
    for s in range(a.repeats):
        t = time.perf_counter()
        scenes.append(world.reset(seed=s))
        gen.append(time.perf_counter() - t)
    print(f"scene generation (10 objects, settled):   {_median(gen)}")
    load = []
    for sc in scenes:
        t = time.perf_counter()
        world.load_scene(sc)
        load.append(time.perf_counter() - t)
    print(f"scene load from a scene file:             {_median(load)}")

    c = world.target_position()
    pose = look_at(c + np.array([-0.25, 0.1, 0.3]), c)
    for w, h in [(256, 256), (320, 320), (400, 400), (512, 512), (800, 800)]:
        cam_world = world if (w, h) == (256, 256) else None
        if cam_world is None:
            cam_world = World(WorldConfig(object_set=a.object_set, camera=CameraConfig(width=w, height=h)))
            cam_world.load_scene(world.scene)
        ts = []
        for _ in range(a.repeats):
            t = time.perf_counter()
            cam_world.render(pose)
            ts.append(time.perf_counter() - t)
        tag = " (default)" if (w, h) == (256, 256) else ""
        print(f"view capture {w}x{h}{tag:<10}           {_median(ts)}")
        if cam_world is not world:
            cam_world.close()

    mot, sim = [], []
    offsets = [np.array(o) for o in ([-0.25, 0.1, 0.3], [-0.15, -0.2, 0.3], [-0.3, 0.0, 0.2], [0.0, 0.2, 0.35], [-0.2, -0.1, 0.35])]
    for i in range(a.repeats):
        world.load_scene(scenes[i % len(scenes)])
        c = world.target_position()
        t = time.perf_counter()
        rep = world.move_camera_to(look_at(c + offsets[i % len(offsets)], c))
        if rep.ok:
            mot.append(time.perf_counter() - t)
            sim.append(rep.sim_time)
        else:
            print(f"  (motion {i} refused: {rep.reason})")
    if mot:
        print(f"arm motion to a view (IK+checks+sim):     {_median(mot)}; sim time median {statistics.median(sim):.2f} s")

    for gripper in ("arm", "free_hand"):
        gw = world if gripper == "arm" else World(WorldConfig(object_set=a.object_set, gripper="free_hand"))
        ts, outcomes = [], []
        names = ["tomato_soup_can", "banana", "foam_brick"] if a.object_set == "ycb" else gw.objects.names()
        for i in range(4 * a.repeats):
            if len(ts) == a.repeats:
                break
            gw.single_object_scene(names[i % len(names)])
            g = _top_down(gw)
            t = time.perf_counter()
            r = gw.execute_grasps([g])
            if r.executed_index is not None:  # time executed grasps only (a refusal takes no simulation)
                ts.append(time.perf_counter() - t)
                outcomes.append(r.outcome.value)
        print(f"grasp execution ({gripper:9}, isolated): {_median(ts)}; outcomes {outcomes}")
        if gw is not world:
            gw.close()

    rss0 = proc.memory_info().rss
    t = time.perf_counter()
    for i in range(a.resets):
        world.load_scene(scenes[i % len(scenes)])
        if i % 20 == 0:
            world.render(pose)
    rss1 = proc.memory_info().rss
    print(
        f"memory: RSS {rss0 / 2**20:.0f} MB before, {rss1 / 2**20:.0f} MB after {a.resets} scene resets "
        f"(growth {(rss1 - rss0) / 2**20:+.1f} MB; {(time.perf_counter() - t) / a.resets * 1000:.0f} ms per reset)"
    )
    world.close()


if __name__ == "__main__":
    main()
