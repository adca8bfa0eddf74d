"""The shipped benchmark scene files parse, name existing objects, and load into a world."""
from __future__ import annotations

import json
from pathlib import Path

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


def test_regenerating_a_shipped_scene_from_its_seed_is_bitwise_identical():
    """Scene generation is reproducible: seed 0 today gives exactly the committed file."""
    from activegrasp_env.world import World

    shipped = Scene.load(SCENES / "procedural" / "0000.json")
    with World() as w:
        assert w.generate_scene(shipped.seed).to_dict() == shipped.to_dict()
