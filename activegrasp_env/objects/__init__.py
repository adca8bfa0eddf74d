"""Object sets: the 30 YCB objects (collision rebuilt with V-HACD, cached; the benchmark's test set), a
procedural set shipped with pybullet, generated primitives, "training" = procedural + primitives, and "shapes" (primitives shaped like the YCB objects
the benchmark drops most).
``get_object_set(name, **kwargs)`` is the one way in; see ``docs/objects.md``.

Modules: :mod:`.base` (spec, set interface, loading), :mod:`.ycb`, :mod:`.vhacd` (the collision cache),
:mod:`.procedural` and :mod:`.procedural_list` (the tool that makes the procedural list), :mod:`.primitives`
(generated shapes, cached), :mod:`.union` (a set made of sets).
"""
from __future__ import annotations


from ..naming import did_you_mean
from .base import ObjectSet, ObjectSpec, apply_dynamics, load_object
from .primitives import PrimitiveObjectSet
from .procedural import ProceduralObjectSet
from .union_set import UnionObjectSet
from .vhacd import VhacdParams, run_vhacd
from .ycb import PAPER_OBJECTS, ROLLING_OBJECTS, YcbAssetsMissingError, YcbObjectSet

OBJECT_SETS = ("procedural", "ycb", "primitives", "training", "shapes")


def get_object_set(name: str, **kwargs) -> ObjectSet:
    """The object set called ``name`` (one of :data:`OBJECT_SETS`); kwargs go to its constructor.

    ``"training"`` is the union of ``"procedural"`` and ``"primitives"``: its ``list_path`` goes to the
    procedural set, every other kwarg (``cache_dir``, ``per_kind``, ``seed``) to the primitives. ``"shapes"`` is
    primitives of :data:`~.primitives.SHAPE_KINDS` only (boxes, slabs, rounded boxes, oval bottles, plates,
    capsules: the shapes the benchmark drops most), a training set; never YCB.
    """
    if name == "ycb":
        return YcbObjectSet(**kwargs)
    if name == "procedural":
        return ProceduralObjectSet(**kwargs)
    if name == "primitives":
        return PrimitiveObjectSet(**kwargs)
    if name == "shapes":
        from .primitives import SHAPE_KINDS

        return PrimitiveObjectSet(**{"kinds": SHAPE_KINDS, **kwargs, "name": "shapes"})
    if name == "training":
        procedural = ProceduralObjectSet(kwargs.pop("list_path", None))
        return UnionObjectSet([procedural, PrimitiveObjectSet(**kwargs)], "training")
    raise ValueError(f"unknown object set {name!r}{did_you_mean(str(name), OBJECT_SETS)}; valid: {list(OBJECT_SETS)}")


__all__ = [
    "ObjectSpec", "ObjectSet", "YcbObjectSet", "ProceduralObjectSet", "PrimitiveObjectSet", "UnionObjectSet",
    "VhacdParams", "YcbAssetsMissingError",
    "PAPER_OBJECTS", "ROLLING_OBJECTS", "get_object_set", "apply_dynamics", "load_object", "run_vhacd", "OBJECT_SETS",
]
