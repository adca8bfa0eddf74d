"""The "shapes" training set: primitives shaped like the YCB objects the benchmark drops most, on the real simulator."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import trimesh

from activegrasp_env.config import SceneConfig, WorldConfig
from activegrasp_env.objects import get_object_set
from activegrasp_env.objects.primitives import (
    ALL_KINDS, KINDS, MASS_RANGE, PACKED_DENSITY, SHAPE_KINDS, SOLID_DENSITY, kind_of,
)
from activegrasp_env.objects.vhacd import count_obj_groups
from activegrasp_env.world import World

NEW = [k for k in SHAPE_KINDS if k not in KINDS]
PIECES = {"slab": 1, "rounded_box": 1, "plate": 1, "oval_bottle": 2}


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def shapes(cache):
    s = get_object_set("shapes", cache_dir=cache)
    s.build_all()
    return s


def test_the_set_holds_only_its_kinds_and_leaves_training_as_it_was(cache, shapes):
    names = shapes.names()
    assert shapes.name == "shapes" and len(names) == 40 * len(SHAPE_KINDS) == 240 and names == sorted(names)
    assert {kind_of(n) for n in names} == set(SHAPE_KINDS) and set(NEW) == {"slab", "rounded_box", "oval_bottle", "plate"}
    # "training" (and so every dataset and scene made from it) is unchanged by the new kinds
    training = get_object_set("training", cache_dir=cache)
    assert len(training) == 1169 and not {kind_of(n) for n in training.names() if n.startswith("primitives/")} & set(NEW)
    # an object both sets hold is the same object (same files, same spec)
    assert shapes.spec("primitives/box_07") == training.spec("primitives/box_07")
    assert kind_of("primitives/oval_bottle_03") == "oval_bottle" and set(ALL_KINDS) == set(KINDS) | set(NEW)
    with pytest.raises(ValueError, match="not a primitive name"):
        kind_of("primitives/oval_bottle")
    with pytest.raises(ValueError, match="kinds must be"):
        get_object_set("primitives", kinds=("box", "boxx"))
    with pytest.raises(ValueError, match="did you mean 'shapes'"):
        get_object_set("shape")


def test_new_kinds_are_closed_heavy_enough_and_shaped_as_their_ycb_counterparts(shapes):
    for kind in NEW:
        metas = {n: shapes.entry(n) for n in shapes.names() if kind_of(n) == kind}
        for n, m in metas.items():
            d = shapes.directory(n)
            mesh = trimesh.load(d / "visual.obj", force="mesh")
            assert mesh.is_watertight and mesh.is_volume and np.abs(mesh.center_mass).max() < 1e-4, n
            assert count_obj_groups(d / "collision.obj") == m["pieces"] == PIECES[kind], n
            assert PACKED_DENSITY[0] <= m["density"] <= PACKED_DENSITY[1], n
            assert m["mass"] == pytest.approx(np.clip(m["volume"] * m["density"], *MASS_RANGE), rel=1e-4), n
            ext = np.sort(m["extents"])
            assert ext[0] >= 0.008 and ext[-1] <= 0.221, (n, ext)
            if kind == "slab":  # one side the hand closes across, two wider than its 8 cm opening
                assert ext[0] <= 0.065 and ext[1] >= 0.085, (n, ext)
            if kind == "plate":  # thin: the fingers reach at most 1.8 cm down its side
                assert ext[0] <= 0.018, (n, ext)
            if kind == "oval_bottle":  # elliptical sections: longer across x than across y
                assert m["extents"][0] > 1.2 * m["extents"][1] - 1e-6, (n, m["extents"])
        densities = [m["density"] for m in metas.values()]
        assert np.ptp(densities) > 400 and min(densities) != SOLID_DENSITY, kind  # drawn per object, not one value


@pytest.mark.parametrize("kind", NEW)
def test_every_new_kind_rests_on_the_table(cache, shapes, kind):
    cfg = WorldConfig(object_set="shapes", object_set_kwargs={"cache_dir": str(cache)}, gripper="free_hand")
    with World(cfg) as w:
        w.single_object_scene(f"primitives/{kind}_00")
        b, cl = w.body_ids[0], w.client
        pos0, _ = p.getBasePositionAndOrientation(b, physicsClientId=cl)
        w.step(120)
        pos1, _ = p.getBasePositionAndOrientation(b, physicsClientId=cl)
        assert np.linalg.norm(np.subtract(pos1, pos0)) < 0.002, "drifts"
        gaps = [c[8] for c in p.getClosestPoints(b, w.table_id, 0.01, physicsClientId=cl)]
        assert gaps and -0.002 < min(gaps) < 0.002, "not resting on the table"


def test_shapes_clutter_is_made_of_shapes_and_reloads_from_its_file(cache, shapes):
    cfg = WorldConfig(object_set="shapes", object_set_kwargs={"cache_dir": str(cache)}, gripper="free_hand",
                      scene=SceneConfig(num_objects=6))
    with World(cfg) as w:
        scene = w.generate_scene(4)
        assert scene.object_set == "shapes" and len(scene.objects) == 6
        assert all(o.name in shapes for o in scene.objects)
        w.load_scene(scene)
        assert len(w.body_ids) == 6
