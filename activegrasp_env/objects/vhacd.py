"""The YCB collision cache: V-HACD convex decompositions and rewritten URDFs, keyed by content.

An entry lives under ``<cache>/ycb/<name>/<mesh sha256[:16]>-<vhacd params hash[:8]>/`` and holds the
hulls (``collision.obj``), a URDF with the original visual mesh and the hulls, and ``meta.json`` (hull
count, extents, parameters). Every write is atomic, so concurrent builders never leave partial files, and a
lock file beside each entry (``.<entry>.lock``) makes a second builder wait for the first instead of repeating it.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from ..assets import sha256_file
from ..files import atomic_write_text, exclusive


@dataclass(frozen=True)
class VhacdParams:
    """Parameters of ``pybullet.vhacd`` (V-HACD 2) for the YCB collision shapes.

    Units: the meshes are in metres, and V-HACD's ``concavity``/``gamma`` are absolute, so they are
    much smaller than V-HACD's defaults (0.0025/0.00125), which leave the mug's handle or the drill's
    grip as one hull. With these defaults (pybullet 3.2.7): banana 6 hulls, hammer 9, power_drill 8, scissors 25,
    mug 62, clamps 36-79.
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
    hulls = count_obj_groups(tmp_out)
    os.replace(tmp_out, dst)
    return hulls


def count_obj_groups(obj_path: str | os.PathLike) -> int:
    """Number of ``o`` groups (convex pieces) in an OBJ file; the file is closed before returning."""
    with open(obj_path, encoding="utf-8", errors="replace") as f:
        return sum(1 for line in f if line.startswith("o "))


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
<!-- Generated by activegrasp_env.objects.vhacd from {src_urdf}: visual = original mesh,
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


def build_entry(root: str, name: str, cache_dir: str, params: VhacdParams) -> dict:
    """Build (or reuse) one object's cache entry; returns its meta dict. Safe to run in a subprocess."""
    root_p = Path(root)
    src_obj = root_p / name / "textured.obj"
    entry = Path(cache_dir) / "ycb" / name / f"{sha256_file(src_obj)[:16]}-{params.key()}"
    collision = entry / "collision.obj"
    meta_path = entry / "meta.json"
    built = False
    if not collision.is_file():
        # One builder per entry: a second process (a test or benchmark worker) waits here instead of running
        # the same decomposition (seconds to half a minute an object) beside it.
        with exclusive(entry.parent / f".{entry.name}.lock"):
            if not collision.is_file():
                run_vhacd(str(src_obj), str(collision), params)
                built = True
    # The URDF holds absolute paths into `root`, so its file name carries a hash of that path.
    root_key = hashlib.sha256(str(root_p.resolve()).encode()).hexdigest()[:8]
    urdf = entry / f"{name}-{root_key}.urdf"
    text = _rewrite_urdf(root_p / f"{name}.urdf", name, src_obj.resolve(), collision.resolve())
    if not urdf.is_file() or urdf.read_text() != text:
        atomic_write_text(urdf, text)
    meta = None
    if meta_path.is_file() and not built:
        with contextlib.suppress(ValueError, OSError):
            meta = json.loads(meta_path.read_text())
    if meta is None:
        hulls = count_obj_groups(collision)
        meta = {"name": name, "hulls": hulls, "extents": _obj_extents(collision),
                "vhacd": dataclasses.asdict(params), "source_sha256": sha256_file(src_obj)}
        atomic_write_text(meta_path, json.dumps(meta, indent=1))
    meta = dict(meta)
    meta["urdf"] = str(urdf)
    meta["built"] = built
    return meta
