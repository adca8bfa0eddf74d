"""A set made of other sets, e.g. ``"training"`` = procedural + primitives (never YCB, the test set)."""
from __future__ import annotations

from typing import Sequence

from .base import ObjectSet, ObjectSpec


class UnionObjectSet(ObjectSet):
    """The objects of several sets under one name; their names (already set-qualified, e.g.
    ``"procedural/023"``, ``"primitives/cup_03"``) must not collide, and ``spec`` asks the set that owns the name."""

    def __init__(self, sets: Sequence[ObjectSet], name: str):
        if not sets:
            raise ValueError("a union needs at least one object set")
        self.name = name
        self.sets = tuple(sets)
        self._owner: dict[str, ObjectSet] = {}
        for s in self.sets:
            for n in s.names():
                if n in self._owner:
                    raise ValueError(f"object {n!r} is in both {self._owner[n].name!r} and {s.name!r}")
                self._owner[n] = s
        self._names = sorted(self._owner)

    def names(self) -> list[str]:
        """Sorted names of every member set's objects."""
        return list(self._names)

    def spec(self, name: str) -> ObjectSpec:
        """Spec of one object, from the set it belongs to."""
        self._check_name(name)
        return self._owner[name].spec(name)
