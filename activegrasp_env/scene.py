"""A clutter scene as data: which objects, at which scale and settled pose; JSON round-trip."""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from activegrasp_assets import asset_path

SCENE_FORMAT = 1


@dataclass(frozen=True)
class SceneObject:
    """One object of a scene, at rest."""

    name: str
    """Name within its object set (e.g. ``"banana"`` or ``"procedural/023"``)."""
    scale: float
    """Uniform scale applied when loading."""
    position: tuple[float, float, float]
    """World position of the object's base (centre-of-mass frame, as PyBullet reports it), metres."""
    orientation: tuple[float, float, float, float]
    """Unit quaternion (x, y, z, w) of the object's base."""


@dataclass(frozen=True)
class Scene:
    """A settled clutter scene that loads back into the identical simulator state."""

    object_set: str
    """Name of the object set the objects come from (``"ycb"`` or ``"procedural"``)."""
    objects: tuple[SceneObject, ...]
    """The objects, in load order."""
    target: int = 0
    """Index into ``objects`` of the object to grasp."""
    seed: int | None = None
    """Seed the scene was generated from, if any (informational)."""
    meta: dict = field(default_factory=dict)
    """Free-form notes (generation statistics)."""

    def __post_init__(self) -> None:
        if not self.objects:
            raise ValueError("a scene needs at least one object")
        if not 0 <= self.target < len(self.objects):
            raise ValueError(f"target index {self.target} out of range [0, {len(self.objects) - 1}]")
        for o in self.objects:
            vals = list(o.position) + list(o.orientation) + [o.scale]
            if not all(math.isfinite(v) for v in vals):
                raise ValueError(f"object {o.name!r} has a non-finite pose or scale")

    @property
    def target_name(self) -> str:
        """Name of the target object."""
        return self.objects[self.target].name

    def with_target(self, target: int) -> "Scene":
        """The same scene with another target index."""
        return Scene(self.object_set, self.objects, target, self.seed, dict(self.meta))

    def to_dict(self) -> dict:
        """A JSON-ready dict (floats keep their exact value: Python writes the shortest round-trip repr)."""
        return {
            "format": SCENE_FORMAT,
            "object_set": self.object_set,
            "target": self.target,
            "seed": self.seed,
            "meta": self.meta,
            "objects": [asdict(o) for o in self.objects],
        }

    @staticmethod
    def from_dict(d: dict) -> "Scene":
        """Parse a dict written by :meth:`to_dict`; ValueError on anything malformed."""
        if not isinstance(d, dict):
            raise ValueError(f"a scene description is a JSON object (dict) with 'format', 'object_set', 'objects' and "
                             f"'target', got {type(d).__name__}")
        try:
            if d.get("format") != SCENE_FORMAT:
                raise ValueError(f"unsupported scene format {d.get('format')!r} (this version reads {SCENE_FORMAT})")
            objs = tuple(
                SceneObject(
                    name=str(o["name"]),
                    scale=float(o["scale"]),
                    position=tuple(float(v) for v in o["position"]),
                    orientation=tuple(float(v) for v in o["orientation"]),
                )
                for o in d["objects"]
            )
            for o in objs:
                if len(o.position) != 3 or len(o.orientation) != 4:
                    raise ValueError(f"object {o.name!r}: position needs 3 values and orientation 4")
            return Scene(str(d["object_set"]), objs, int(d["target"]), d.get("seed"), dict(d.get("meta", {})))
        except (KeyError, TypeError, AttributeError) as e:
            raise ValueError(f"malformed scene description: {e!r}") from e

    def save(self, path: str | Path) -> None:
        """Write the scene as a small JSON file."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @staticmethod
    def load(path: str | Path) -> "Scene":
        """Read a scene JSON file."""
        try:
            d = json.loads(Path(path).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{path}: not a valid scene JSON file ({e})") from e
        try:
            return Scene.from_dict(d)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None


# -- scene pools -------------------------------------------------------------------------------------------------
SCENE_ASSETS_DIR = asset_path("scenes")
"""The scene files shipped in the repository: ``<set>/`` (fixed benchmark scenes) and ``pool/<set>/``."""


def shipped_pool_dir(object_set: str) -> Path:
    """Directory of the shipped scene pool of an object set (``assets/scenes/pool/<set>``; may not exist)."""
    return SCENE_ASSETS_DIR / "pool" / object_set


@dataclass(frozen=True)
class ScenePool:
    """A directory of pre-generated scene files, from which seeded env resets draw a scene.

    Generating a scene (dropping and settling the objects) is the slow part of a reset; loading a saved
    one is not. A pool is written by ``python -m benchmarks.make_scenes`` and described by its
    ``index.json``: ``{"object_set", "num_objects", "object_names", "scenes": [{"file", "seed", "target"}]}``.

    An entry's ``target`` (an object name of its scene, optional) is the target of the scene the pool gives; the
    scene file's own where it is left out. Several entries may share a file with different targets, so a pool can
    be a list of (scene, target) pairs, e.g. the targets the first initial view sees least
    (``python -m benchmarks.protocol_pool``). A pool may also be named by its index file instead
    of its directory (``data/scenes/rl_train/occluded.json``; the files are relative to the index file's folder),
    so one folder of scenes holds several pools.
    """

    root: Path
    """The directory holding ``index.json`` and the scene files."""
    object_set: str
    """Object set of every scene in the pool."""
    num_objects: int | None
    """Objects per scene when the pool was generated (``SceneConfig.num_objects``); None if not recorded."""
    files: tuple[str, ...]
    """Scene file names, relative to ``root``, in pool-index order."""
    seeds: tuple[int | None, ...]
    """The seed each scene was generated from."""
    object_names: frozenset[str]
    """Every object name the pool's scenes use (to check them against an object set cheaply)."""
    targets: tuple[str | None, ...] = ()
    """Per entry, the target's object name (None: the scene file's own target)."""
    index_file: str = "index.json"
    """The index file's name in ``root``."""

    @staticmethod
    def load(root: str | Path) -> "ScenePool":
        """Read a pool's ``index.json``; FileNotFoundError if there is none, ValueError if it is malformed."""
        root = Path(root)
        if root.suffix == ".json":  # the index file itself: one folder of scenes, several pools
            index_path, root = root, root.parent
        else:
            index_path = root / "index.json"
        if not index_path.is_file():
            raise FileNotFoundError(f"no scene pool at {index_path} (a pool is a folder with index.json, or an index "
                                    "file); make one with: python -m benchmarks.make_scenes --pool --object-set SET")
        try:
            d = json.loads(index_path.read_text())
            entries = d["scenes"]
            files = tuple(str(e["file"]) for e in entries)
            seeds = tuple(None if e.get("seed") is None else int(e["seed"]) for e in entries)
            pool = ScenePool(
                root=root,
                object_set=str(d["object_set"]),
                num_objects=None if d.get("num_objects") is None else int(d["num_objects"]),
                files=files,
                seeds=seeds,
                object_names=frozenset(str(n) for n in d.get("object_names", ())),
                targets=tuple(None if e.get("target") is None else str(e["target"]) for e in entries),
                index_file=index_path.name,
            )
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{index_path}: not a valid scene pool index ({e!r})") from e
        if not files:
            raise ValueError(f"{index_path}: the pool holds no scenes")
        return pool

    def __len__(self) -> int:
        return len(self.files)

    def scene(self, index: int) -> Scene:
        """The ``index``-th scene of the pool (read from its file)."""
        if not 0 <= index < len(self.files):
            raise IndexError(f"scene pool index {index} out of range [0, {len(self.files) - 1}]")
        path = self.root / self.files[index]
        scene = Scene.load(path)
        if scene.object_set != self.object_set:
            raise ValueError(f"{path}: object set {scene.object_set!r}, pool says {self.object_set!r}")
        target = self.targets[index] if index < len(self.targets) else None
        if target is not None and target != scene.target_name:
            names = [o.name for o in scene.objects]
            if target not in names:
                raise ValueError(f"{self.root / self.index_file}: entry {index} names target {target!r}, which "
                                 f"{path.name} does not hold; its objects: {names}")
            scene = scene.with_target(names.index(target))
        return scene
