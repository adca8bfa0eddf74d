"""Object sets: the 30 YCB objects (collision rebuilt with V-HACD, cached) and a procedural set
shipped with pybullet (``pybullet_data/random_urdfs`` and a few other small objects).

Every pybullet call here passes ``physicsClientId``: several worlds may coexist in one process.

* ``get_object_set("ycb")`` reads the directory in ``$ACTIVEGRASP_YCB_DIR`` (or ``root=``); its
  collision shapes and rewritten URDFs go to ``$ACTIVEGRASP_CACHE_DIR`` (default
  ``~/.cache/activegrasp``), under ``ycb/<name>/<mesh sha256[:16]>-<vhacd params hash[:8]>/``.
* ``get_object_set("procedural")`` reads ``activegrasp_env/data/procedural_objects.json``, made offline by
  ``tools/make_procedural_list.py``.

See ``docs/objects.md``.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import tempfile
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pybullet as p

from activegrasp_env.assets import YCB_DIR_ENV, read_manifest, sha256_file

CACHE_DIR_ENV = "ACTIVEGRASP_CACHE_DIR"
DATA_DIR = Path(__file__).resolve().parent / "data"
PROCEDURAL_LIST_PATH = DATA_DIR / "procedural_objects.json"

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


@dataclass(frozen=True)
class ObjectSpec:
    """Everything needed to put one object in a world."""

    name: str
    """Set-qualified name, e.g. ``"banana"`` or ``"procedural/023"``."""
    urdf_path: str
    """Absolute path of a URDF ready for ``p.loadURDF``."""
    scale: float = 1.0
    """``globalScaling`` to apply at load."""
    mass: float | None = None
    """kg, set with ``changeDynamics`` after load (None keeps the URDF's)."""
    lateral_friction: float = 0.9
    rolling_friction: float = 0.0
    spinning_friction: float = 0.0
    extents: tuple[float, float, float] | None = None
    """Axis-aligned box size (m) at ``scale``, loaded with identity orientation."""


class ObjectSet:
    """A named, deterministic collection of objects."""

    name: str = ""

    def names(self) -> list[str]:
        """Sorted names of the objects in this set."""
        raise NotImplementedError

    def spec(self, name: str) -> ObjectSpec:
        """The spec of one object; ValueError listing the valid names if unknown."""
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self.names())

    def __contains__(self, name: object) -> bool:
        return name in self.names()

    def _check_name(self, name: str) -> None:
        if name not in self.names():
            raise ValueError(f"unknown object {name!r} in set {self.name!r}; valid names: {self.names()}")

    def sample(self, rng: np.random.Generator, n: int, replace: bool = False) -> list[ObjectSpec]:
        """``n`` specs drawn uniformly with ``rng``: without replacement unless ``replace=True``."""
        names = self.names()
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        if not replace and n > len(names):
            raise ValueError(f"cannot draw {n} distinct objects from set {self.name!r} of {len(names)}; "
                             "pass replace=True")
        idx = rng.choice(len(names), size=n, replace=replace)
        return [self.spec(names[int(i)]) for i in idx]


# ----------------------------------------------------------------------------------------------
# loading


def apply_dynamics(client: int, body_id: int, spec: ObjectSpec) -> None:
    """Set the spec's mass (split over links by their current masses) and frictions on every link."""
    links = [-1] + list(range(p.getNumJoints(body_id, physicsClientId=client)))
    masses = None
    if spec.mass is not None:
        current = [p.getDynamicsInfo(body_id, i, physicsClientId=client)[0] for i in links]
        total = sum(current)
        if len(links) == 1 or total <= 0:
            masses = [spec.mass] + [m for m in current[1:]]
        else:
            masses = [spec.mass * m / total for m in current]
    for k, link in enumerate(links):
        kwargs = dict(
            lateralFriction=spec.lateral_friction,
            rollingFriction=spec.rolling_friction,
            spinningFriction=spec.spinning_friction,
        )
        if masses is not None:
            kwargs["mass"] = masses[k]
        p.changeDynamics(body_id, link, physicsClientId=client, **kwargs)


def load_object(client: int, spec: ObjectSpec, position: Sequence[float] = (0.0, 0.0, 0.0),
                orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> int:
    """Load ``spec`` at a pose (inertia computed by pybullet from the collision shape); returns the body id."""
    body = p.loadURDF(spec.urdf_path, basePosition=list(position), baseOrientation=list(orientation),
                      globalScaling=float(spec.scale), physicsClientId=client)
    apply_dynamics(client, body, spec)
    return body


# ----------------------------------------------------------------------------------------------
# YCB


class YcbAssetsMissingError(FileNotFoundError):
    """The YCB directory is unset, absent or lacks files of the manifest."""


@dataclass(frozen=True)
class VhacdParams:
    """Parameters of ``pybullet.vhacd`` (V-HACD 2) for the YCB collision shapes.

    Units: the meshes are in metres, and V-HACD's ``concavity``/``gamma`` are absolute, so they are
    much smaller than V-HACD's defaults (0.0025/0.00125), which leave the mug's handle or the drill's
    grip as one hull. Measured with these defaults (pybullet 3.2.7, 2 cores): all 30 objects in about
    2 minutes; banana 6 hulls, hammer 9, power_drill 8, scissors 25, mug 62, clamps 36-79.
    """

    resolution: int = 1_000_000
    """Max voxels of the voxelization (pybullet's default; 100k gives 3-4 hulls for banana/drill/hammer)."""
    concavity: float = 0.0001
    """Max concavity of a part before it is split further."""
    gamma: float = 0.0001
    """Max concavity allowed when merging hulls back together."""
    depth: int = 20
    """Max clipping stages."""
    alpha: float = 0.05
    """Bias toward clipping along symmetry planes."""
    beta: float = 0.05
    """Bias toward clipping along revolution axes."""
    max_vertices_per_hull: int = 64
    """Max vertices of each convex hull."""
    min_volume_per_hull: float = 0.0001
    """Adaptive sampling of the hulls."""
    plane_downsampling: int = 4
    convexhull_downsampling: int = 4
    pca: int = 0
    mode: int = 0
    """0: voxel-based, 1: tetrahedron-based."""

    def key(self) -> str:
        """Short hash of the parameters, part of the cache key."""
        blob = json.dumps(dataclasses.asdict(self), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:8]


def default_cache_dir() -> Path:
    """``$ACTIVEGRASP_CACHE_DIR`` or ``~/.cache/activegrasp``."""
    env = os.environ.get(CACHE_DIR_ENV)
    return Path(env).expanduser() if env else Path("~/.cache/activegrasp").expanduser()


@contextlib.contextmanager
def _silence_stdout():
    """Silence C-level stdout (V-HACD prints its whole progress log there)."""
    try:
        import sys
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def run_vhacd(src_obj: str, dst_obj: str, params: VhacdParams) -> int:
    """Decompose ``src_obj`` into convex hulls written atomically to ``dst_obj`` (one ``o`` group each); returns the hull count."""
    dst = Path(dst_obj)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tag = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp_out = dst.with_name(f".{dst.stem}.{tag}.tmp.obj")
    tmp_log = dst.with_name(f".{dst.stem}.{tag}.log")
    client = p.connect(p.DIRECT)
    try:
        with _silence_stdout():
            p.vhacd(str(src_obj), str(tmp_out), str(tmp_log),
                    concavity=params.concavity, alpha=params.alpha, beta=params.beta, gamma=params.gamma,
                    minVolumePerCH=params.min_volume_per_hull, resolution=params.resolution,
                    maxNumVerticesPerCH=params.max_vertices_per_hull, depth=params.depth,
                    planeDownsampling=params.plane_downsampling,
                    convexhullDownsampling=params.convexhull_downsampling, pca=params.pca, mode=params.mode,
                    physicsClientId=client)
    finally:
        p.disconnect(client)
        tmp_log.unlink(missing_ok=True)
    if not tmp_out.is_file() or tmp_out.stat().st_size == 0:
        tmp_out.unlink(missing_ok=True)
        raise RuntimeError(f"pybullet.vhacd produced no output for {src_obj}")
    hulls = sum(1 for line in tmp_out.open() if line.startswith("o "))
    os.replace(tmp_out, dst)
    return hulls


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _origin_of(elem: ET.Element | None) -> tuple[str, str]:
    origin = elem.find("origin") if elem is not None else None
    if origin is None:
        return "0 0 0", "0 0 0"
    return origin.get("xyz", "0 0 0"), origin.get("rpy", "0 0 0")


def _rewrite_urdf(src_urdf: Path, name: str, visual_obj: Path, collision_obj: Path) -> str:
    """URDF text with the original visual mesh and the cached collision OBJ, both by absolute path."""
    root = ET.parse(src_urdf).getroot()
    link = root.find("link")
    vis_xyz, vis_rpy = _origin_of(link.find("visual"))
    col_xyz, col_rpy = _origin_of(link.find("collision"))
    mass_el = link.find("inertial/mass")
    mass = mass_el.get("value") if mass_el is not None else "0.1"
    link_name = link.get("name", "base_link")
    return f"""<?xml version="1.0"?>
<!-- Generated by activegrasp_env.object_sets from {src_urdf}: visual = original mesh,
     collision = V-HACD hulls (one convex piece per 'o' group). Inertia is computed by pybullet. -->
<robot name="{name}">
  <link name="{link_name}">
    <visual>
      <origin xyz="{vis_xyz}" rpy="{vis_rpy}"/>
      <geometry><mesh filename="{visual_obj}" scale="1 1 1"/></geometry>
      <material name="texture"><color rgba="1 1 1 1"/></material>
    </visual>
    <collision>
      <origin xyz="{col_xyz}" rpy="{col_rpy}"/>
      <geometry><mesh filename="{collision_obj}" scale="1 1 1"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>
    </inertial>
  </link>
</robot>
"""


def _obj_extents(obj_path: Path) -> tuple[float, float, float]:
    """Box size of an OBJ's vertices (pybullet's getAABB would add its ~5 mm contact margin per side)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    with open(obj_path) as f:
        for line in f:
            if line.startswith("v "):
                v = np.array(line.split()[1:4], dtype=float)
                lo = np.minimum(lo, v)
                hi = np.maximum(hi, v)
    return tuple(float(x) for x in hi - lo)  # type: ignore[return-value]


def _build_entry(root: str, name: str, cache_dir: str, params: VhacdParams) -> dict:
    """Build (or reuse) one object's cache entry; returns its meta dict. Safe to run in a subprocess."""
    root_p = Path(root)
    src_obj = root_p / name / "textured.obj"
    entry = Path(cache_dir) / "ycb" / name / f"{sha256_file(src_obj)[:16]}-{params.key()}"
    collision = entry / "collision.obj"
    meta_path = entry / "meta.json"
    built = False
    if not collision.is_file():
        run_vhacd(str(src_obj), str(collision), params)
        built = True
    # The URDF holds absolute paths into `root`, so its file name carries a hash of that path.
    root_key = hashlib.sha256(str(root_p.resolve()).encode()).hexdigest()[:8]
    urdf = entry / f"{name}-{root_key}.urdf"
    text = _rewrite_urdf(root_p / f"{name}.urdf", name, src_obj.resolve(), collision.resolve())
    if not urdf.is_file() or urdf.read_text() != text:
        _write_atomic(urdf, text)
    meta = None
    if meta_path.is_file() and not built:
        with contextlib.suppress(ValueError, OSError):
            meta = json.loads(meta_path.read_text())
    if meta is None:
        hulls = sum(1 for line in collision.open() if line.startswith("o "))
        meta = {"name": name, "hulls": hulls, "extents": _obj_extents(collision),
                "vhacd": dataclasses.asdict(params), "source_sha256": sha256_file(src_obj)}
        _write_atomic(meta_path, json.dumps(meta, indent=1))
    meta = dict(meta)
    meta["urdf"] = str(urdf)
    meta["built"] = built
    return meta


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
            self._meta[name] = _build_entry(str(self.root), name, str(self.cache_dir), self.vhacd)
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
                futs = {ex.submit(_build_entry, str(self.root), n, str(self.cache_dir), self.vhacd): n for n in todo}
                for fut in tqdm(as_completed(futs), total=len(futs), desc="YCB collision", disable=not progress):
                    self._meta[futs[fut]] = fut.result()
        else:
            for n in tqdm(todo, desc="YCB collision", disable=not progress or not todo):
                self._meta[n] = _build_entry(str(self.root), n, str(self.cache_dir), self.vhacd)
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


# ----------------------------------------------------------------------------------------------
# procedural


def pybullet_data_dir() -> Path:
    """Directory of the ``pybullet_data`` package."""
    import pybullet_data
    return Path(pybullet_data.getDataPath())


class ProceduralObjectSet(ObjectSet):
    """Objects shipped with pybullet that fit the Franka hand, listed in ``data/procedural_objects.json``."""

    name = "procedural"

    def __init__(self, list_path: str | os.PathLike | None = None):
        self.list_path = Path(list_path) if list_path is not None else PROCEDURAL_LIST_PATH
        if not self.list_path.is_file():
            raise FileNotFoundError(f"procedural object list {self.list_path} is missing; "
                                    "make it with: python tools/make_procedural_list.py")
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


OBJECT_SETS = ("procedural", "ycb")


def get_object_set(name: str, **kwargs) -> ObjectSet:
    """The object set called ``name`` ("ycb" or "procedural"); kwargs go to its constructor."""
    if name == "ycb":
        return YcbObjectSet(**kwargs)
    if name == "procedural":
        return ProceduralObjectSet(**kwargs)
    raise ValueError(f"unknown object set {name!r}; valid: {list(OBJECT_SETS)}")


__all__ = [
    "ObjectSpec", "ObjectSet", "YcbObjectSet", "ProceduralObjectSet", "VhacdParams", "YcbAssetsMissingError",
    "PAPER_OBJECTS", "ROLLING_OBJECTS", "get_object_set", "apply_dynamics", "load_object", "default_cache_dir",
    "run_vhacd", "OBJECT_SETS",
]
