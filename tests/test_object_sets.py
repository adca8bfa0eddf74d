"""Object sets on the real simulator: YCB (cached V-HACD collision) and procedural (pybullet_data)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from activegrasp_env.assets import read_manifest
from activegrasp_env.objects import vhacd as vhacd_mod
from activegrasp_env.objects import ycb as ycb_mod
from activegrasp_env.objects import (
    PAPER_OBJECTS, ObjectSpec, ProceduralObjectSet, VhacdParams, YcbAssetsMissingError, YcbObjectSet,
    apply_dynamics, get_object_set, load_object,
)

YCB_DIR = os.environ.get("ACTIVEGRASP_YCB_DIR")
needs_ycb = pytest.mark.skipif(not YCB_DIR or not Path(YCB_DIR).is_dir(),
                               reason="ACTIVEGRASP_YCB_DIR is not set (CI sets it to the shared YCB copy)")
FAST = VhacdParams(resolution=100_000)  # for cache-mechanics tests: a second or so per object


@pytest.fixture
def world():
    c = p.connect(p.DIRECT)
    p.setGravity(0, 0, -9.81, physicsClientId=c)
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
    p.createMultiBody(0, plane, physicsClientId=c)
    yield c
    p.disconnect(c)


def settle(c: int, body: int, steps: int = 720) -> tuple[np.ndarray, float, float]:
    for _ in range(steps):
        p.stepSimulation(physicsClientId=c)
    pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=c)
    lin, ang = p.getBaseVelocity(body, physicsClientId=c)
    return np.array(pos), float(np.linalg.norm(lin)), float(np.linalg.norm(ang))


def drop(c: int, spec: ObjectSpec, yaw: float = 0.0) -> int:
    h = max(spec.extents) if spec.extents else 0.2
    return load_object(c, spec, (0, 0, 0.5 * h + 0.01), p.getQuaternionFromEuler([0, 0, yaw]))


# ------------------------------------------------------------------------------ registry


def test_get_object_set_unknown():
    with pytest.raises(ValueError, match="procedural.*ycb|ycb.*procedural"):
        get_object_set("shapenet")


def test_paper_objects_are_in_manifest():
    names = {r[:-5] for r in read_manifest() if "/" not in r and r.endswith(".urdf")}
    assert len(PAPER_OBJECTS) == 15 and set(PAPER_OBJECTS) <= names and len(names) == 30


# ------------------------------------------------------------------------------ YCB errors


def test_ycb_unset_dir_error(monkeypatch):
    monkeypatch.delenv("ACTIVEGRASP_YCB_DIR", raising=False)
    with pytest.raises(YcbAssetsMissingError, match="python -m activegrasp_env.assets download ycb --dir"):
        get_object_set("ycb")


def test_ycb_missing_dir_error(tmp_path):
    d = tmp_path / "nope"
    with pytest.raises(FileNotFoundError) as e:
        YcbObjectSet(root=d)
    msg = str(e.value)
    assert isinstance(e.value, YcbAssetsMissingError)
    assert f"download ycb --dir {d}" in msg and f"export ACTIVEGRASP_YCB_DIR={d}" in msg


@needs_ycb
def test_ycb_incomplete_dir_error(tmp_path):
    d = tmp_path / "ycb"
    shutil.copytree(YCB_DIR, d)
    os.chmod(d / "mug", 0o755)
    (d / "mug" / "textured.obj").unlink()
    (d / "plum.urdf").unlink()
    with pytest.raises(YcbAssetsMissingError) as e:
        YcbObjectSet(root=d, cache_dir=tmp_path / "cache")
    msg = str(e.value)
    assert "mug/textured.obj" in msg and "plum.urdf" in msg and "2 of" in msg
    assert f"download ycb --dir {d.resolve()}" in msg


# ------------------------------------------------------------------------------ YCB building


@needs_ycb
def test_ycb_names_and_unknown(tmp_path):
    s = YcbObjectSet(cache_dir=tmp_path)
    assert s.names() == sorted(s.names()) and len(s.names()) == 30
    with pytest.raises(ValueError, match="banana"):
        s.spec("bananna")


@needs_ycb
def test_ycb_cache_reuse_and_invalidation(tmp_path):
    root = tmp_path / "ycb"
    root.mkdir()
    for f in ("strawberry.urdf", "ycb_mass.json"):
        shutil.copy(Path(YCB_DIR) / f, root / f)
    shutil.copytree(Path(YCB_DIR) / "strawberry", root / "strawberry")
    os.chmod(root / "strawberry", 0o755)
    # only strawberry is needed for this test: point the set at a one-object manifest view
    full = read_manifest()
    manifest = {k: v for k, v in full.items() if k.startswith("strawberry") or k == "ycb_mass.json"}
    orig = ycb_mod.read_manifest
    ycb_mod.read_manifest = lambda *a: manifest
    try:
        cache = tmp_path / "cache"
        s = YcbObjectSet(root=root, cache_dir=cache, vhacd=FAST)
        m1 = s.entry("strawberry")
        assert m1["built"]
        col = Path(m1["urdf"]).parent / "collision.obj"
        mtime = col.stat().st_mtime_ns
        m2 = YcbObjectSet(root=root, cache_dir=cache, vhacd=FAST).entry("strawberry")
        assert not m2["built"] and col.stat().st_mtime_ns == mtime and m2["urdf"] == m1["urdf"]
        # other parameters -> another entry
        m3 = YcbObjectSet(root=root, cache_dir=cache, vhacd=VhacdParams(resolution=50_000)).entry("strawberry")
        assert m3["built"] and Path(m3["urdf"]).parent != col.parent
        # a changed mesh -> another entry
        obj = root / "strawberry" / "textured.obj"
        os.chmod(obj, 0o644)
        with open(obj, "a") as f:
            f.write("\n# changed\n")
        m4 = YcbObjectSet(root=root, cache_dir=cache, vhacd=FAST).entry("strawberry")
        assert m4["built"] and Path(m4["urdf"]).parent not in (col.parent, Path(m3["urdf"]).parent)
        assert not list(cache.rglob("*.tmp*"))
    finally:
        ycb_mod.read_manifest = orig


@needs_ycb
def test_ycb_rewritten_urdf_and_mug_is_concave(tmp_path, world):
    s = YcbObjectSet(cache_dir=tmp_path, vhacd=FAST)  # the defaults take ~25 s for the mug: see the slow test
    spec = s.spec("mug")
    text = Path(spec.urdf_path).read_text()
    assert str(Path(YCB_DIR).resolve() / "mug" / "textured.obj") in text and "collision.obj" in text
    assert "0.018858606464151616 -0.01657296231165061 -0.026898852026976835" in text  # original offsets
    meta = s.entry("mug")
    assert meta["hulls"] > 4
    assert spec.mass == pytest.approx(0.118) and spec.lateral_friction >= 0.8
    body = load_object(world, spec, (0, 0, 0.5))
    # one compound collision shape made of many hulls: a ray down the cup goes well below the rim
    lo, hi = p.getAABB(body, -1, physicsClientId=world)
    # find the cup opening: probe a small grid of vertical rays, the deepest hit must be far below the top
    depths = []
    for x in np.linspace(lo[0], hi[0], 15):
        for y in np.linspace(lo[1], hi[1], 15):
            hit = p.rayTest([x, y, hi[2] + 0.05], [x, y, lo[2] - 0.05], physicsClientId=world)[0]
            if hit[0] == body:
                depths.append(hi[2] - hit[3][2])
    assert max(depths) > 0.05  # the mug is ~8 cm tall: a convex hull would stop every ray at the rim
    info = p.getDynamicsInfo(body, -1, physicsClientId=world)
    assert info[0] == pytest.approx(0.118)
    assert not np.allclose(info[2], [1e-3, 1e-3, 1e-3])  # inertia from the collision shape, not the file


@needs_ycb
def test_ycb_rolling_friction(tmp_path, world):
    s = YcbObjectSet(cache_dir=tmp_path, vhacd=FAST)
    ball, box = s.spec("tennis_ball"), s.spec("gelatin_box")
    assert ball.rolling_friction == pytest.approx(0.001) and ball.spinning_friction == pytest.approx(0.001)
    assert box.rolling_friction == 0.0
    body = load_object(world, ball, (0, 0, 0.2))
    info = p.getDynamicsInfo(body, -1, physicsClientId=world)
    assert info[1] == pytest.approx(ball.lateral_friction) and info[6] == pytest.approx(0.001)
    assert info[7] == pytest.approx(0.001)


@pytest.mark.slow
@needs_ycb
def test_all_ycb_build_load_and_settle(world):
    """Uses the real cache ($ACTIVEGRASP_CACHE_DIR or ~/.cache/activegrasp): ~2 min the first time."""
    s = get_object_set("ycb")
    s.build_all()
    for i, name in enumerate(s.names()):
        spec = s.spec(name)
        assert Path(spec.urdf_path).is_file() and spec.mass and spec.mass > 0
        x = (i % 6) * 0.4
        y = (i // 6) * 0.4
        h = max(spec.extents)
        body = load_object(world, spec, (x, y, 0.5 * h + 0.01))
        assert body >= 0
    for _ in range(960):
        p.stepSimulation(physicsClientId=world)
    for i, name in enumerate(s.names()):
        body = i + 1
        pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=world)
        lin, ang = p.getBaseVelocity(body, physicsClientId=world)
        contacts = p.getContactPoints(body, 0, physicsClientId=world)  # body 0 is the plane
        assert contacts, f"{name} is not resting on the plane"
        assert min(c[8] for c in contacts) > -0.005, f"{name} sinks into the plane"
        assert pos[2] < max(s.spec(name).extents), f"{name} is not resting"
        assert np.linalg.norm(lin) < 0.05, f"{name} still moving ({np.linalg.norm(lin):.3f} m/s)"
        assert np.hypot(pos[0] - (i % 6) * 0.4, pos[1] - (i // 6) * 0.4) < 0.15, f"{name} rolled away"


# ------------------------------------------------------------------------------ procedural


def test_procedural_list_and_sampling():
    s = get_object_set("procedural")
    names = s.names()
    assert len(names) >= 100 and names == sorted(names)
    assert all(n.startswith("procedural/") for n in names)
    a = s.sample(np.random.default_rng(3), 5)
    b = s.sample(np.random.default_rng(3), 5)
    assert [x.name for x in a] == [x.name for x in b] and len({x.name for x in a}) == 5
    assert [x.name for x in s.sample(np.random.default_rng(4), 5)] != [x.name for x in a]
    assert len(s.sample(np.random.default_rng(0), len(names) + 3, replace=True)) == len(names) + 3
    with pytest.raises(ValueError, match="replace=True"):
        s.sample(np.random.default_rng(0), len(names) + 1)
    with pytest.raises(ValueError, match="procedural/000"):
        s.spec("procedural/nope")
    spec = s.spec(names[0])
    assert Path(spec.urdf_path).is_file() and spec.scale > 0 and spec.mass > 0
    assert max(spec.extents) <= 0.2


def _tool():
    from activegrasp_env.objects import procedural_list

    return procedural_list


def test_procedural_every_object_loads(world):
    s = ProceduralObjectSet()
    for name in s.names():
        spec = s.spec(name)
        body = load_object(world, spec, (0, 0, 1.0))
        lo, hi = p.getAABB(body, -1, physicsClientId=world)
        size = np.subtract(hi, lo)
        # getAABB adds pybullet's contact margin (a few mm a side) to the stored vertex box
        assert np.all(size >= np.array(spec.extents) - 1e-3), name
        assert np.all(size <= np.array(spec.extents) + 0.03), name
        assert p.getDynamicsInfo(body, -1, physicsClientId=world)[0] == pytest.approx(spec.mass)
        p.removeBody(body, physicsClientId=world)


def test_procedural_sample_settles_and_fits_the_hand(world):
    tool = _tool()
    s = ProceduralObjectSet()
    max_w = s.info["max_rest_width"]
    assert max_w <= 0.07
    for spec in s.sample(np.random.default_rng(0), 30):
        body = drop(world, spec)
        pos, lin, ang = settle(world, body, 480)
        assert lin < 0.05 and pos[2] > -0.01, spec.name
        verts = tool.mesh_vertices(Path(spec.urdf_path)) * spec.scale
        _, orn = p.getBasePositionAndOrientation(body, physicsClientId=world)
        R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        width = tool.min_horizontal_width(verts @ R.T + pos)
        assert width <= max_w + 0.005, f"{spec.name}: {width:.3f} m wide at rest"
        assert 0.03 <= max(spec.extents) <= 0.2
        p.removeBody(body, physicsClientId=world)


def test_apply_dynamics_multiple_worlds():
    s = ProceduralObjectSet()
    spec = s.spec(s.names()[0])
    a, b = p.connect(p.DIRECT), p.connect(p.DIRECT)
    try:
        ba = p.loadURDF(spec.urdf_path, globalScaling=spec.scale, physicsClientId=a)
        bb = p.loadURDF(spec.urdf_path, globalScaling=spec.scale, physicsClientId=b)
        apply_dynamics(b, bb, ObjectSpec(name="x", urdf_path=spec.urdf_path, mass=0.321, lateral_friction=0.5))
        assert p.getDynamicsInfo(bb, -1, physicsClientId=b)[0] == pytest.approx(0.321)
        assert p.getDynamicsInfo(ba, -1, physicsClientId=a)[0] != pytest.approx(0.321)
    finally:
        p.disconnect(a)
        p.disconnect(b)


@needs_ycb
def test_ycb_concurrent_builders_do_not_corrupt_the_cache(tmp_path):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(vhacd_mod.build_entry, YCB_DIR, "strawberry", str(tmp_path), FAST) for _ in range(2)]
        metas = [f.result() for f in futs]
    assert metas[0]["urdf"] == metas[1]["urdf"]
    assert sorted(m["built"] for m in metas) == [False, True]  # the second builder waited and reused the first's
    col = Path(metas[0]["urdf"]).parent / "collision.obj"
    assert vhacd_mod.count_obj_groups(col) == metas[0]["hulls"] >= 1
    assert not list(tmp_path.rglob("*.tmp*")) and not list(tmp_path.rglob("*.log"))
    c = p.connect(p.DIRECT)
    try:
        assert p.loadURDF(metas[0]["urdf"], physicsClientId=c) >= 0
    finally:
        p.disconnect(c)
