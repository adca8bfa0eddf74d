"""The generated primitives set and the "training" union, on the real simulator (about 30 s on one core)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import trimesh

from activegrasp_env.config import SceneConfig, WorldConfig
from activegrasp_env.env_config import EnvConfig
from activegrasp_env.objects import (
    OBJECT_SETS, PrimitiveObjectSet, ProceduralObjectSet, UnionObjectSet, get_object_set, load_object,
)
from activegrasp_env.objects.primitives import KINDS, MASS_RANGE, SHELL_DENSITY, SOLID_DENSITY, SHELL_KINDS, cache_key
from activegrasp_env.objects.vhacd import count_obj_groups
from activegrasp_env.world import World

PIECES = {"box": 1, "cylinder": 1, "sphere": 1, "capsule": 1, "ellipsoid": 1, "bottle": 2, "tool": 2,
          "cup": 1 + 16, "bowl": 1 + 4 * 16, "mug": 1 + 16 + 6}


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def prims(cache) -> PrimitiveObjectSet:
    s = PrimitiveObjectSet(cache_dir=cache)
    s.build_all()
    return s


@pytest.fixture(scope="module")
def world(cache, prims):
    w = World(WorldConfig(object_set="primitives", object_set_kwargs={"cache_dir": str(cache)}))
    yield w
    w.close()


def _files(root: Path) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*")) if f.is_file()}


# ------------------------------------------------------------------------------ the set and its files


def test_names(prims):
    names = prims.names()
    assert len(names) == 40 * len(KINDS) == 400 and names == sorted(names) and len(set(names)) == 400
    assert all(re.fullmatch(r"primitives/[a-z]+_\d\d", n) for n in names)
    assert {n.split("/")[1].rsplit("_", 1)[0] for n in names} == set(KINDS)
    assert prims.root == Path(prims.root.parents[1]) / "primitives" / cache_key(0, 40)


def test_sizes_and_masses(prims):
    for kind in KINDS:
        metas = [prims.entry(n) for n in prims.names() if f"/{kind}_" in n]
        ext = np.array([m["extents"] for m in metas])
        assert ext.min(axis=1).min() >= 0.015 and ext.min(axis=1).max() <= 0.091, kind  # a graspable side
        assert ext.max() <= 0.2 + 1e-6, kind
        assert (ext.min(axis=1) > 0.075).sum() <= len(metas) // 4, kind  # a few too wide (at most a quarter): negatives
        density = SHELL_DENSITY if kind in SHELL_KINDS else SOLID_DENSITY
        for m in metas:
            assert MASS_RANGE[0] <= m["mass"] <= MASS_RANGE[1]
            assert m["mass"] == pytest.approx(np.clip(m["volume"] * density, *MASS_RANGE), rel=1e-4)


def test_meshes(prims):
    for n in prims.names():
        d, meta = prims.directory(n), prims.entry(n)
        mesh = trimesh.load(d / "visual.obj", force="mesh")
        assert mesh.is_watertight and mesh.is_volume, n
        assert mesh.volume == pytest.approx(meta["volume"], rel=1e-3), n
        assert np.abs(mesh.center_mass).max() < 1e-4, n  # the link origin is the centre of mass
        groups = count_obj_groups(d / "collision.obj")
        assert groups == meta["pieces"] == PIECES[meta["kind"]], n
        urdf = (d / "model.urdf").read_text()
        assert 'filename="visual.obj"' in urdf and 'filename="collision.obj"' in urdf


def test_builds_are_deterministic_and_reused(tmp_path, prims):
    a = PrimitiveObjectSet(cache_dir=tmp_path / "a", per_kind=2)
    b = PrimitiveObjectSet(cache_dir=tmp_path / "b", per_kind=2)
    a.build_all(), b.build_all()
    fa, fb = _files(a.root), _files(b.root)
    assert len(fa) == 20 * 4 and fa == fb
    assert not [f for f in fa if Path(f).name.startswith(".")]  # no temporary file left
    # An object depends on the seed and its own name only: the same bytes in the 12-per-kind set.
    assert all(prims.root.joinpath(f).read_bytes() == data for f, data in fa.items())
    mtimes = {f: (a.root / f).stat().st_mtime_ns for f in fa}
    PrimitiveObjectSet(cache_dir=tmp_path / "a", per_kind=2).build_all()
    assert {f: (a.root / f).stat().st_mtime_ns for f in fa} == mtimes  # reused, not rebuilt
    other = PrimitiveObjectSet(cache_dir=tmp_path / "c", per_kind=2, seed=1)
    assert other.entry("primitives/cup_00")["extents"] != a.entry("primitives/cup_00")["extents"]


def test_cache_dir_env(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVEGRASP_CACHE_DIR", str(tmp_path))
    assert PrimitiveObjectSet(per_kind=3, seed=5).root == tmp_path / "primitives" / cache_key(5, 3)


def test_extents_match_aabb(prims):
    c = p.connect(p.DIRECT)
    try:
        for n in prims.names():
            spec = prims.spec(n)
            b = load_object(c, spec, (0, 0, 1))
            lo, hi = p.getAABB(b, physicsClientId=c)
            extra = np.subtract(hi, lo) - np.array(spec.extents)  # pybullet adds its contact margin per side
            assert np.all(extra > -0.001) and np.all(extra < 0.008), (n, extra)
            p.removeBody(b, physicsClientId=c)
    finally:
        p.disconnect(c)


# ------------------------------------------------------------------------------ in a world


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_settles(world, kind):
    name = f"primitives/{kind}_00"
    world.single_object_scene(name)
    b, cl = world.body_ids[0], world.client
    pos0, orn0 = p.getBasePositionAndOrientation(b, physicsClientId=cl)
    world.step(120)
    pos1, orn1 = p.getBasePositionAndOrientation(b, physicsClientId=cl)
    assert np.linalg.norm(np.subtract(pos1, pos0)) < 0.002, "drifts"
    assert abs(abs(float(np.dot(orn0, orn1))) - 1) < 1e-4, "turns"
    tilt = np.degrees(np.arccos(np.clip(np.array(p.getMatrixFromQuaternion(orn1))[8], -1, 1)))
    assert tilt < 5, f"tipped over by {tilt:.1f} deg"
    gaps = [c[8] for c in p.getClosestPoints(b, world.table_id, 0.01, physicsClientId=cl)]
    assert gaps and -0.002 < min(gaps) < 0.002, "not resting on the table"
    assert np.hypot(pos1[0] - 0.5, pos1[1]) < 0.01


@pytest.mark.parametrize("kind", ["cup", "bowl", "mug"])
def test_open_kinds_are_hollow(world, prims, kind):
    """A 1 cm ball dropped into the opening ends on the inside floor, below the rim, inside the footprint."""
    name = f"primitives/{kind}_00"
    meta = prims.entry(name)
    world.single_object_scene(name)
    cl = world.client
    pos, orn = p.getBasePositionAndOrientation(world.body_ids[0], physicsClientId=cl)
    R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    rim = np.array(pos) + R @ np.array(meta["opening"]["center"])
    r = 0.01
    ball = p.createMultiBody(0.01, p.createCollisionShape(p.GEOM_SPHERE, radius=r, physicsClientId=cl),
                             basePosition=(rim + [0, 0, 0.03]).tolist(), physicsClientId=cl)
    world.step(240)
    q, _ = p.getBasePositionAndOrientation(ball, physicsClientId=cl)
    floor = rim[2] - meta["params"]["height"] + meta["params"]["bottom"]
    assert np.hypot(q[0] - rim[0], q[1] - rim[1]) < meta["opening"]["radius"] - r + 1e-3
    assert q[2] < rim[2] - r and q[2] < floor + r + 0.004, (q[2], floor, rim[2])


# ------------------------------------------------------------------------------ registry and union


def test_unknown_names(prims):
    with pytest.raises(ValueError, match="did you mean .*'primitives/cup_03'"):
        prims.spec("primitives/cup_3")
    with pytest.raises(ValueError, match="did you mean 'primitives'"):
        get_object_set("primitive")
    with pytest.raises(ValueError, match="did you mean 'training'"):
        get_object_set("trainig")
    with pytest.raises(ValueError, match="object_set"):
        EnvConfig(object_set="primitive")
    assert {"primitives", "training"} <= set(OBJECT_SETS)
    assert EnvConfig(object_set="training").object_set == "training"


def test_training_union(cache, prims):
    t = get_object_set("training", cache_dir=cache)
    proc = ProceduralObjectSet()
    assert t.name == "training" and isinstance(t, UnionObjectSet)
    assert set(t.names()) == set(proc.names()) | set(prims.names()) and len(t) == len(proc) + 400
    assert t.spec("primitives/mug_02") == prims.spec("primitives/mug_02")
    assert t.spec(proc.names()[0]) == proc.spec(proc.names()[0])
    with pytest.raises(ValueError, match="did you mean .*'primitives/bowl_01'"):
        t.spec("primitives/bowl_1")
    with pytest.raises(ValueError, match="in both"):
        UnionObjectSet([prims, prims], "twice")


def test_primitive_clutter(world, prims):
    scene = world.generate_scene(3)
    assert len(scene.objects) == 10 and scene.object_set == "primitives"
    assert all(o.name in prims for o in scene.objects)


def test_training_clutter(cache, prims):
    cfg = WorldConfig(object_set="training", object_set_kwargs={"cache_dir": str(cache)}, gripper="free_hand",
                      scene=SceneConfig(num_objects=8))
    with World(cfg) as w:
        scene = w.generate_scene(11)
        names = [o.name for o in scene.objects]
        assert len(names) == 8 and scene.object_set == "training" and all(n in w.objects for n in names)
        assert json.loads(json.dumps(scene.to_dict()))["object_set"] == "training"
