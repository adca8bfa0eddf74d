"""The shipped benchmark scene files parse, name existing objects, and load into a world."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from activegrasp_env.objects import get_object_set
from activegrasp_env.scene import Scene

SCENES = Path(__file__).resolve().parents[1] / "assets" / "scenes"


@pytest.mark.parametrize("set_name", ["procedural", "ycb"])
def test_shipped_scene_files_are_valid(set_name, request):
    root = SCENES / set_name
    index = json.loads((root / "index.json").read_text())
    assert index["object_set"] == set_name and len(index["scenes"]) >= 10
    kwargs = {"root": request.getfixturevalue("ycb_dir")} if set_name == "ycb" else {}
    names = set(get_object_set(set_name, **kwargs).names())
    for entry in index["scenes"]:
        scene = Scene.load(root / entry["file"])
        assert scene.object_set == set_name and scene.seed == entry["seed"]
        assert scene.target_name == entry["target"]
        assert {o.name for o in scene.objects} <= names


def test_a_shipped_procedural_scene_loads_into_a_world():
    from activegrasp_env.world import World

    with World() as w:
        scene = Scene.load(SCENES / "procedural" / "0000.json")
        w.load_scene(scene)
        assert len(w.body_ids) == len(scene.objects)


def _assert_regenerates(shipped: Scene) -> None:
    """Regenerating ``shipped`` from its seed: bitwise the same twice on this host, and the committed file up to
    the physics' host bits. The objects, scales and drop order come from numpy's seeded generator (the same on
    every host); the settled poses come from an 8 s drop through libm's exp/sin/atan2, whose FMA and non-FMA
    variants differ in the last bit, and a chaotic settle can roll one object elsewhere. Measured on scenes
    0000-0009 with glibc's non-FMA maths forced (GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F) against
    the committed files: every file differs in its bits, the median object moved 0.0001-0.22 mm, the farthest
    up to 59 mm. So: the same objects in the same order, and a median displacement under 2 mm (9x the worst)."""
    from activegrasp_env.world import World

    with World() as w:
        a = w.generate_scene(shipped.seed).to_dict()
        b = w.generate_scene(shipped.seed).to_dict()
    assert a == b  # deterministic on one host, bit for bit
    ref = shipped.to_dict()
    assert [(o["name"], o["scale"]) for o in a["objects"]] == [(o["name"], o["scale"]) for o in ref["objects"]]
    assert (a["seed"], a["target"], a["object_set"]) == (ref["seed"], ref["target"], ref["object_set"])
    moved = np.linalg.norm(np.array([o["position"] for o in a["objects"]])
                           - np.array([o["position"] for o in ref["objects"]]), axis=1)
    assert np.median(moved) < 2e-3, moved


def test_regenerating_a_shipped_scene_from_its_seed_gives_the_committed_file():
    _assert_regenerates(Scene.load(SCENES / "procedural" / "0000.json"))


# -- the scene pools that seeded env resets draw from ------------------------------------------------------------
POOL = SCENES / "pool"


@pytest.mark.parametrize("set_name", ["procedural", "ycb"])
def test_shipped_scene_pools_are_valid(set_name, request):
    from activegrasp_env.scene import ScenePool, shipped_pool_dir

    assert shipped_pool_dir(set_name) == POOL / set_name
    pool = ScenePool.load(POOL / set_name)
    assert pool.object_set == set_name and pool.num_objects == 10 and len(pool) >= 100
    fixed = {e["seed"] for e in json.loads((SCENES / set_name / "index.json").read_text())["scenes"]}
    assert not fixed & set(pool.seeds), "pool seeds must be disjoint from the fixed benchmark scenes"
    assert len(set(pool.seeds)) == len(pool)
    kwargs = {"root": request.getfixturevalue("ycb_dir")} if set_name == "ycb" else {}
    names = set(get_object_set(set_name, **kwargs).names())
    assert pool.object_names <= names
    used = set()
    for i in range(len(pool)):
        scene = pool.scene(i)
        assert scene.seed == pool.seeds[i] and len(scene.objects) == 10
        used |= {o.name for o in scene.objects}
    assert used == pool.object_names


def test_scene_pools_are_small():
    total = sum(f.stat().st_size for f in POOL.rglob("*") if f.is_file())
    assert total < 2_000_000, f"the shipped scene pools take {total} bytes"


def test_regenerating_a_pool_scene_from_its_seed_gives_the_committed_scene():
    from activegrasp_env.scene import ScenePool

    pool = ScenePool.load(POOL / "procedural")
    _assert_regenerates(pool.scene(len(pool) - 1))


def test_scene_pool_errors_are_clear(tmp_path):
    from activegrasp_env.scene import ScenePool

    with pytest.raises(FileNotFoundError, match="make_scenes"):
        ScenePool.load(tmp_path)
    (tmp_path / "index.json").write_text('{"object_set": "procedural", "scenes": []}')
    with pytest.raises(ValueError, match="no scenes"):
        ScenePool.load(tmp_path)
    (tmp_path / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a valid scene pool index"):
        ScenePool.load(tmp_path)


def test_a_pool_index_names_its_targets_and_may_be_a_file_of_its_own(tmp_path):
    """A pool's entries may share a scene file with different targets (by object name), and a pool may be named by
    its index file, so one folder of scenes holds several pools; a target the scene lacks is a clear error."""
    import shutil

    from activegrasp_env.scene import ScenePool

    src = Scene.load(SCENES / "procedural" / "0000.json")
    shutil.copy(SCENES / "procedural" / "0000.json", tmp_path / "0000.json")
    names = [o.name for o in src.objects]
    others = [i for i in range(len(names)) if i != src.target][:2]
    index = {"object_set": "procedural", "num_objects": 10, "object_names": sorted(set(names)),
             "scenes": [{"file": "0000.json", "seed": src.seed, "target": names[i]} for i in others]
             + [{"file": "0000.json", "seed": src.seed}]}
    (tmp_path / "hidden.json").write_text(json.dumps(index))
    pool = ScenePool.load(tmp_path / "hidden.json")
    assert len(pool) == 3 and pool.root == tmp_path
    assert [pool.scene(i).target for i in range(3)] == [*others, src.target]  # no target: the file's own
    assert pool.scene(0).objects == src.objects
    with pytest.raises(FileNotFoundError, match="make_scenes"):
        ScenePool.load(tmp_path)  # the folder has no index.json of its own
    index["scenes"][0]["target"] = "procedural/no_such"
    (tmp_path / "bad.json").write_text(json.dumps(index))
    with pytest.raises(ValueError, match="entry 0 names target 'procedural/no_such'"):
        ScenePool.load(tmp_path / "bad.json").scene(0)
