"""The 30 YCB objects of ``$ACTIVEGRASP_YCB_DIR`` (or ``root=``), with V-HACD collision shapes built lazily
into the cache (``$ACTIVEGRASP_CACHE_DIR``, default ``~/.cache/activegrasp``; see :mod:`.vhacd`).
See ``docs/objects.md``.
"""
from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable

from ..assets import YCB_DIR_ENV, read_manifest
from ..paths import cache_dir as default_cache_dir
from .base import ObjectSet, ObjectSpec
from .vhacd import VhacdParams, build_entry

PAPER_OBJECTS: tuple[str, ...] = (
    "banana", "cracker_box", "foam_brick", "gelatin_box", "hammer", "master_chef_can", "medium_clamp",
    "mustard_bottle", "pear", "potted_meat_can", "power_drill", "scissors", "strawberry", "tennis_ball",
    "tomato_soup_can",
)
"""The 15 YCB objects of the ActiveGrasp paper's simulated set that have Google-16k scans."""

ROLLING_OBJECTS: frozenset[str] = frozenset({
    "apple", "orange", "peach", "plum", "lemon", "pear", "strawberry", "tennis_ball", "racquetball",
    "master_chef_can", "tomato_soup_can", "tuna_fish_can", "large_marker",
})
"""YCB objects that are balls or cylinders: they get rolling/spinning friction so they settle."""

YCB_LATERAL_FRICTION = 0.9
ROLLING_FRICTION = 0.001
SPINNING_FRICTION = 0.001


class YcbAssetsMissingError(FileNotFoundError):
    """The YCB directory is unset, absent or lacks files of the manifest."""


class YcbObjectSet(ObjectSet):
    """The 30 YCB objects of ``$ACTIVEGRASP_YCB_DIR``, with V-HACD collision shapes built lazily into a cache."""

    name = "ycb"

    def __init__(self, root: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None,
                 vhacd: VhacdParams | None = None, objects: Iterable[str] | None = None):
        env = os.environ.get(YCB_DIR_ENV)
        if root is None and not env:
            raise YcbAssetsMissingError(
                f"the YCB object directory is not set: ${YCB_DIR_ENV} is empty and no root= was given.\n"
                + _how_to_get("<D>"))
        self.root = Path(root if root is not None else env).expanduser().resolve()
        self.cache_dir = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
        self.vhacd = vhacd or VhacdParams()
        self._manifest = read_manifest()
        self._check_dir()
        masses_path = self.root / "ycb_mass.json"
        self._masses: dict[str, float] = json.loads(masses_path.read_text()) if masses_path.is_file() else {}
        all_names = sorted(f[:-5] for f in self._manifest if "/" not in f and f.endswith(".urdf"))
        if objects is not None:
            objects = list(objects)
            unknown = sorted(set(objects) - set(all_names))
            if unknown:
                raise ValueError(f"unknown YCB object(s) {unknown}; valid names: {all_names}")
            all_names = sorted(objects)
        self._names = all_names
        self._meta: dict[str, dict] = {}

    def _check_dir(self) -> None:
        if not self.root.is_dir():
            raise YcbAssetsMissingError(f"YCB directory {self.root} does not exist.\n" + _how_to_get(str(self.root)))
        missing = [rel for rel in sorted(self._manifest) if not (self.root / rel).is_file()]
        if missing:
            shown = "\n  ".join(missing[:20]) + (f"\n  ... and {len(missing) - 20} more" if len(missing) > 20 else "")
            raise YcbAssetsMissingError(
                f"YCB directory {self.root} is incomplete: {len(missing)} of {len(self._manifest)} manifest files "
                f"missing:\n  {shown}\n" + _how_to_get(str(self.root)))

    def names(self) -> list[str]:
        """Sorted names of the YCB objects."""
        return list(self._names)

    def entry(self, name: str) -> dict:
        """Cache metadata of one object (urdf, hulls, extents, ...), building its collision shape if needed."""
        self._check_name(name)
        if name not in self._meta:
            self._meta[name] = build_entry(str(self.root), name, str(self.cache_dir), self.vhacd)
        return self._meta[name]

    def build_all(self, names: Iterable[str] | None = None, workers: int | None = None,
                  progress: bool = True) -> dict[str, dict]:
        """Build (or reuse) the cache entries of many objects in parallel processes, with a tqdm bar."""
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from tqdm import tqdm

        todo = [n for n in (list(names) if names is not None else self._names) if n not in self._meta]
        for n in todo:
            self._check_name(n)
        workers = workers or max(1, min(len(todo), os.cpu_count() or 1))
        if todo and workers > 1:
            import multiprocessing as mp
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
                futs = {ex.submit(build_entry, str(self.root), n, str(self.cache_dir), self.vhacd): n for n in todo}
                for fut in tqdm(as_completed(futs), total=len(futs), desc="YCB collision", disable=not progress):
                    self._meta[futs[fut]] = fut.result()
        else:
            for n in tqdm(todo, desc="YCB collision", disable=not progress or not todo):
                self._meta[n] = build_entry(str(self.root), n, str(self.cache_dir), self.vhacd)
        return {n: self._meta[n] for n in (list(names) if names is not None else self._names)}

    def spec(self, name: str) -> ObjectSpec:
        """Spec of one YCB object (builds its cached collision shape on first use)."""
        meta = self.entry(name)
        rolling = name in ROLLING_OBJECTS
        mass = self._masses.get(name)
        if mass is None:  # the URDF masses come from the same official list
            mass_el = ET.parse(self.root / f"{name}.urdf").getroot().find("link/inertial/mass")
            mass = float(mass_el.get("value")) if mass_el is not None else None
        return ObjectSpec(
            name=name, urdf_path=meta["urdf"], scale=1.0, mass=mass, lateral_friction=YCB_LATERAL_FRICTION,
            rolling_friction=ROLLING_FRICTION if rolling else 0.0,
            spinning_friction=SPINNING_FRICTION if rolling else 0.0,
            extents=tuple(float(e) for e in meta["extents"]),  # type: ignore[arg-type]
        )


def _how_to_get(directory: str) -> str:
    return (f"Get the files with:\n  python -m activegrasp_env.assets download ycb --dir {directory}\n"
            f"then:\n  export {YCB_DIR_ENV}={directory}")
