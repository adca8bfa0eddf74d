"""Objects shipped with pybullet that fit the Franka hand (works offline: the default object set).

The list ``activegrasp_env/data/procedural_objects.json`` is made by
``python -m activegrasp_env.objects.procedural_list`` (see that module for the filter).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from ..paths import pybullet_data_dir
from .base import ObjectSet, ObjectSpec

PROCEDURAL_LIST_PATH = Path(__file__).resolve().parents[1] / "data" / "procedural_objects.json"


class ProceduralObjectSet(ObjectSet):
    """Objects shipped with pybullet that fit the Franka hand, listed in ``data/procedural_objects.json``."""

    name = "procedural"

    def __init__(self, list_path: str | os.PathLike | None = None):
        self.list_path = Path(list_path) if list_path is not None else PROCEDURAL_LIST_PATH
        if not self.list_path.is_file():
            raise FileNotFoundError(f"procedural object list {self.list_path} is missing; "
                                    "make it with: python -m activegrasp_env.objects.procedural_list")
        data = json.loads(self.list_path.read_text())
        self.info = {k: v for k, v in data.items() if k != "objects"}
        base = pybullet_data_dir()
        self._specs: dict[str, ObjectSpec] = {}
        for o in data["objects"]:
            self._specs[o["name"]] = ObjectSpec(
                name=o["name"], urdf_path=str(base / o["urdf"]), scale=float(o["scale"]), mass=float(o["mass"]),
                lateral_friction=float(o.get("lateral_friction", 0.9)),
                rolling_friction=float(o.get("rolling_friction", 0.0)),
                spinning_friction=float(o.get("spinning_friction", 0.0)),
                extents=tuple(float(e) for e in o["extents"]),  # type: ignore[arg-type]
            )
        self._names = sorted(self._specs)

    def names(self) -> list[str]:
        """Sorted names, ``procedural/<id>``."""
        return list(self._names)

    def spec(self, name: str) -> ObjectSpec:
        """Spec of one procedural object."""
        self._check_name(name)
        return self._specs[name]
