"""Write ``activegrasp_env/data/procedural_objects.json``: the pybullet_data objects a Franka hand can hold.

Candidates: the 1000 ``pybullet_data/random_urdfs/NNN/NNN.urdf`` blobs (each an OBJ of a few convex
pieces, loaded by pybullet as a compound of hulls) at one global scale (``--scale``, default 0.7:
at scale 1 the blobs are 10-19 cm across, too wide for the hand's 8 cm opening), plus a few other small
objects of pybullet_data at their own scales (``EXTRAS``).

Filter, per candidate, in a DIRECT client with a ground plane:
  1. it loads, and its mesh has a non-degenerate box (every side > 5 mm);
  2. dropped from identity orientation it settles (still after 2 s of simulated time, not fallen through);
  3. in the settled pose, its smallest width over horizontal directions (every 10 degrees, from the
     mesh's vertices) is <= ``--max-width`` (default 0.065 m: the 8 cm opening less 1.5 cm margin);
  4. its largest extent is in [0.03, 0.20] m and its settled height is >= 0.015 m (so fingers can reach it).
Mass: ``density`` (300 kg/m^3) x the box volume x 0.5, clipped to [0.02, 0.5] kg.
Extents stored: mesh vertex box at the scale, identity orientation.

Usage: python -m activegrasp_env.objects.procedural_list [--scale 0.7] [--max-width 0.065] [--out PATH]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p
from tqdm import tqdm

from ..paths import pybullet_data_dir
from .procedural import PROCEDURAL_LIST_PATH

DATA = pybullet_data_dir()
DEFAULT_OUT = PROCEDURAL_LIST_PATH

# name suffix -> (urdf relative to pybullet_data, scale, rolling?)
EXTRAS = {
    "duck": ("duck_vhacd.urdf", 0.7, False),
    "lego": ("lego/lego.urdf", 1.0, False),
    "jenga": ("jenga/jenga.urdf", 1.0, False),
    "mug": ("objects/mug.urdf", 0.6, False),
    "cube_small": ("cube_small.urdf", 1.0, False),
    "sphere_small": ("sphere_small.urdf", 1.0, True),
    "teddy": ("teddy_vhacd.urdf", 0.7, False),
}
DENSITY = 300.0
MIN_EXTENT, MAX_EXTENT, MIN_HEIGHT = 0.03, 0.20, 0.015


def mesh_vertices(urdf: Path) -> np.ndarray | None:
    """Collision-mesh vertices (link frame, URDF mesh scale and origin applied; scale 1); None if not a mesh."""
    link = ET.parse(urdf).getroot().find("link")
    pts = []
    for col in link.findall("collision"):
        mesh = col.find("geometry/mesh")
        if mesh is None:
            box = col.find("geometry/box")
            sph = col.find("geometry/sphere")
            if box is not None:
                s = np.array([float(x) for x in box.get("size").split()]) / 2
                v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * s
            elif sph is not None:
                r = float(sph.get("radius"))
                d = np.array([[math.cos(a) * math.sin(b), math.sin(a) * math.sin(b), math.cos(b)]
                              for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)
                              for b in np.linspace(0, math.pi, 13)])
                v = r * d
            else:
                return None
        else:
            fn = urdf.parent / mesh.get("filename")
            if fn.suffix.lower() != ".obj" or not fn.is_file():
                return None
            with fn.open() as f:
                v = np.array([[float(x) for x in line.split()[1:4]] for line in f if line.startswith("v ")])
            scale = np.array([float(x) for x in mesh.get("scale", "1 1 1").split()])
            v = v * scale
        origin = col.find("origin")
        if origin is not None:
            xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
            rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
            R = np.array(p.getMatrixFromQuaternion(p.getQuaternionFromEuler(rpy))).reshape(3, 3)
            v = v @ R.T + xyz
        pts.append(v)
    return np.concatenate(pts) if pts else None


def min_horizontal_width(world_pts: np.ndarray) -> float:
    """Smallest width of the points' projection over horizontal directions (every 10 degrees)."""
    best = math.inf
    for a in np.deg2rad(np.arange(0, 180, 10)):
        d = np.array([math.cos(a), math.sin(a)])
        proj = world_pts[:, :2] @ d
        best = min(best, float(proj.max() - proj.min()))
    return best


def evaluate(client: int, name: str, rel: str, scale: float, rolling: bool, max_width: float) -> tuple[dict | None, str]:
    """Test one candidate; returns (entry or None, reason)."""
    urdf = DATA / rel
    try:
        verts = mesh_vertices(urdf)
    except Exception as e:  # malformed URDF
        return None, f"parse: {e}"
    if verts is None or len(verts) < 4:
        return None, "no mesh"
    verts = verts * scale
    ext = verts.max(0) - verts.min(0)
    if ext.min() < 0.005:
        return None, "degenerate"
    try:
        body = p.loadURDF(str(urdf), [0, 0, 0.0], globalScaling=scale, physicsClientId=client)
    except p.error as e:
        return None, f"load: {e}"
    try:
        mass = float(np.clip(DENSITY * float(np.prod(ext)) * 0.5, 0.02, 0.5))
        p.changeDynamics(body, -1, mass=mass, lateralFriction=0.9,
                         rollingFriction=0.001 if rolling else 0.0, spinningFriction=0.001 if rolling else 0.0,
                         physicsClientId=client)
        lo, _ = p.getAABB(body, -1, physicsClientId=client)
        p.resetBasePositionAndOrientation(body, [0, 0, -lo[2] + 0.01], [0, 0, 0, 1], physicsClientId=client)
        for _ in range(480):
            p.stepSimulation(physicsClientId=client)
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
        lin, ang = p.getBaseVelocity(body, physicsClientId=client)
        if pos[2] < -0.1 or np.linalg.norm(lin) > 0.05 or np.linalg.norm(ang) > 0.5:
            return None, "did not settle"
        R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        world = verts @ R.T + np.array(pos)
        width = min_horizontal_width(world)
        height = float(world[:, 2].max() - world[:, 2].min())
    finally:
        p.removeBody(body, physicsClientId=client)
    if width > max_width:
        return None, "too wide"
    if not (MIN_EXTENT <= ext.max() <= MAX_EXTENT):
        return None, "size"
    if height < MIN_HEIGHT:
        return None, "too flat"
    entry = {
        "name": f"procedural/{name}", "urdf": rel, "scale": scale, "mass": round(mass, 4),
        "extents": [round(float(e), 5) for e in ext], "rest_width": round(width, 4), "rest_height": round(height, 4),
        "lateral_friction": 0.9,
        "rolling_friction": 0.001 if rolling else 0.0, "spinning_friction": 0.001 if rolling else 0.0,
    }
    return entry, "ok"


def main(argv: list[str] | None = None) -> int:
    """Run the filter over all candidates and write the JSON list."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scale", type=float, default=0.7, help="globalScaling of the random_urdfs blobs")
    ap.add_argument("--max-width", type=float, default=0.065, help="max smallest horizontal width at rest, m")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--limit", type=int, default=None, help="only the first N random_urdfs (for a quick try)")
    args = ap.parse_args(argv)

    client = p.connect(p.DIRECT)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    p.createMultiBody(0, plane, physicsClientId=client)  # ground at z = 0
    candidates = []
    ids = sorted(d.name for d in (DATA / "random_urdfs").iterdir() if d.is_dir())
    if args.limit:
        ids = ids[: args.limit]
    for i in ids:
        candidates.append((i, f"random_urdfs/{i}/{i}.urdf", args.scale, False))
    for name, (rel, scale, rolling) in EXTRAS.items():
        candidates.append((name, rel, scale, rolling))
    kept, reasons = [], {}
    for name, rel, scale, rolling in tqdm(candidates, desc="procedural filter"):
        entry, why = evaluate(client, name, rel, scale, rolling, args.max_width)
        reasons[why] = reasons.get(why, 0) + 1
        if entry is not None:
            kept.append(entry)
    p.disconnect(client)
    out = {
        "description": "pybullet_data objects that a parallel-jaw gripper with an 8 cm opening can hold; "
                       "made by python -m activegrasp_env.objects.procedural_list",
        "pybullet_version": getattr(p, "__version__", None) or _pybullet_version(),
        "random_urdfs_scale": args.scale,
        "max_rest_width": args.max_width,
        "extent_range": [MIN_EXTENT, MAX_EXTENT],
        "min_rest_height": MIN_HEIGHT,
        "density": DENSITY,
        "candidates": len(candidates),
        "rejections": {k: v for k, v in sorted(reasons.items()) if k != "ok"},
        "objects": kept,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    head = json.dumps({k: v for k, v in out.items() if k != "objects"}, indent=1)[:-2]
    body = ",\n".join("  " + json.dumps(o, sort_keys=True) for o in kept)
    args.out.write_text(f'{head},\n "objects": [\n{body}\n ]\n}}\n')  # one object a line
    print(f"kept {len(kept)} of {len(candidates)} -> {args.out}; rejections: {out['rejections']}")
    return 0


def _pybullet_version() -> str | None:
    try:
        from importlib.metadata import version
        return version("pybullet")
    except Exception:
        return None


if __name__ == "__main__":
    sys.exit(main())
