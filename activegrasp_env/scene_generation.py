"""Making scenes in a world: seeded clutter (drop, settle, replace strays) and single resting objects.

Each function builds into the world's freshly reset simulation and records the settled poses as a
:class:`~activegrasp_env.scene.Scene`; :class:`~activegrasp_env.world.World` then loads that scene into a fresh
simulation, so a generated scene and its file give the same state. The world is used only through
:class:`~activegrasp_env.world_api.SceneBuildingWorld`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np
import pybullet as p

from .scene import Scene, SceneObject

if TYPE_CHECKING:
    from .world_api import SceneBuildingWorld


def generate_scene(world: SceneBuildingWorld, seed: int | np.random.Generator) -> Scene:
    """Drop objects one after another into the region, settle, replace strays; the scene (not loaded yet)."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    sc = world.config.scene
    world.build()
    names = world.objects.names()
    placed: list[tuple[int, str, float]] = []
    drops, settle_time = 0, 0.0
    cx, cy = sc.region_center
    sx, sy = sc.region_size
    while len(placed) < sc.num_objects:
        drops += 1
        if drops > sc.num_objects * sc.max_attempts_factor:
            raise RuntimeError(f"could not place {sc.num_objects} objects after {drops - 1} drops")
        used = {n for _, n, _ in placed}
        free = [n for n in names if n not in used] or names
        name = free[int(rng.integers(len(free)))]
        spec = world.objects.spec(name)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        xy = [cx + rng.uniform(-sx / 2, sx / 2), cy + rng.uniform(-sy / 2, sy / 2)]
        top = max([p.getAABB(b, physicsClientId=world.client)[1][2] for b, _, _ in placed] + [0.0])
        radius = 0.5 * float(np.linalg.norm(spec.extents)) if spec.extents else 0.1
        b = world.load_body(spec, [xy[0], xy[1], top + sc.drop_height + radius], q.tolist())
        placed.append((b, name, spec.scale))
        settle_time += settle(world, [x for x, _, _ in placed])
        for entry in list(placed):
            (x, y, z), _ = p.getBasePositionAndOrientation(entry[0], physicsClientId=world.client)
            m = sc.keep_region_margin
            if abs(x - cx) > sx / 2 + m or abs(y - cy) > sy / 2 + m or z < -0.02:
                p.removeBody(entry[0], physicsClientId=world.client)
                placed.remove(entry)
    objs = []
    for b, name, scale in placed:
        pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=world.client)
        objs.append(SceneObject(name, float(scale), tuple(map(float, pos)), tuple(map(float, orn))))
    scene = Scene(
        object_set=world.objects.name,
        objects=tuple(objs),
        target=int(rng.integers(len(objs))),
        seed=None if isinstance(seed, np.random.Generator) else int(seed),
        meta={"drops": drops, "settle_sim_time": round(settle_time, 3)},
    )
    return scene


def single_object_scene(world: SceneBuildingWorld, name: str, xy: Sequence[float] = (0.5, 0.0), yaw: float = 0.0,
                        upright: bool = True) -> Scene:
    """Place one object (resting in its URDF orientation turned by ``yaw``) on the table and settle it; the scene
    (not loaded yet)."""
    spec = world.objects.spec(name)
    world.build()
    q = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]) if upright else np.array([0.7071068, 0.0, 0.0, 0.7071068])
    h = (max(spec.extents) if spec.extents else 0.2) / 2 + 0.01
    b = world.load_body(spec, [xy[0], xy[1], h], q.tolist())
    settle(world, [b])
    pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=world.client)
    return Scene(world.objects.name, (SceneObject(name, float(spec.scale), tuple(map(float, pos)), tuple(map(float, orn))),), 0)


def settle(world: SceneBuildingWorld, bodies: Sequence[int]) -> float:
    """Step until every body is at rest; past the time-out, damp residual motion (rolling) by zeroing velocities."""
    sc, dt = world.config.scene, world.config.time_step
    n_max, n, assists = int(sc.settle_timeout / dt), 0, 0
    while True:
        for _ in range(10):
            p.stepSimulation(physicsClientId=world.client)
        n += 10
        if n * dt >= 0.1 and all(_at_rest(world, b) for b in bodies):
            break
        if n >= n_max:
            if assists >= sc.max_assists:
                break
            assists += 1
            n_max = n + int(0.25 / dt)
            for b in bodies:
                p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=world.client)
    world.sim_time += n * dt
    return n * dt


def _at_rest(world: SceneBuildingWorld, body: int) -> bool:
    v, w = p.getBaseVelocity(body, physicsClientId=world.client)
    sc = world.config.scene
    return float(np.linalg.norm(v)) < sc.settle_linear_velocity and float(np.linalg.norm(w)) < sc.settle_angular_velocity
