"""Object sets: the 30 YCB objects (collision rebuilt with V-HACD, cached) and a procedural set shipped with
pybullet. ``get_object_set(name, **kwargs)`` is the one way in; see ``docs/objects.md``.

Modules: :mod:`.base` (spec, set interface, loading), :mod:`.ycb`, :mod:`.vhacd` (the collision cache),
:mod:`.procedural` and :mod:`.procedural_list` (the tool that makes the procedural list).
"""
from __future__ import annotations

import difflib

from .base import ObjectSet, ObjectSpec, apply_dynamics, load_object
from .procedural import ProceduralObjectSet
from .vhacd import VhacdParams, run_vhacd
from .ycb import PAPER_OBJECTS, ROLLING_OBJECTS, YcbAssetsMissingError, YcbObjectSet

OBJECT_SETS = ("procedural", "ycb")


def get_object_set(name: str, **kwargs) -> ObjectSet:
    """The object set called ``name`` ("ycb" or "procedural"); kwargs go to its constructor."""
    if name == "ycb":
        return YcbObjectSet(**kwargs)
    if name == "procedural":
        return ProceduralObjectSet(**kwargs)
    close = difflib.get_close_matches(str(name), OBJECT_SETS, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ValueError(f"unknown object set {name!r}{hint} valid: {list(OBJECT_SETS)}")


__all__ = [
    "ObjectSpec", "ObjectSet", "YcbObjectSet", "ProceduralObjectSet", "VhacdParams", "YcbAssetsMissingError",
    "PAPER_OBJECTS", "ROLLING_OBJECTS", "get_object_set", "apply_dynamics", "load_object", "run_vhacd", "OBJECT_SETS",
]
