"""The true surface of an object as a trimesh, in its URDF link frame or where it lies in a world.

Every object set describes an object by a URDF whose first visual mesh is its true surface (the collision
geometry may be convex hulls). Grasp sampling and SDF labels read that mesh; nothing here changes the
simulation.

PyBullet reports a body's pose at its centre of mass (the URDF's inertial origin), not at the URDF link
frame; :func:`link_pose` undoes that offset, so :func:`body_mesh` matches the body's collision AABB.
"""
from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p

from ..geometry import invert, pose_matrix


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, pi, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(pi), np.sin(pi), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(text: str | None, n: int, default: float) -> np.ndarray:
    vals = [float(v) for v in (text or "").split()]
    if not vals:
        return np.full(n, default)
    return np.array(vals * n if len(vals) == 1 else vals, dtype=np.float64)[:n]


@functools.lru_cache(maxsize=256)
def _link_mesh(urdf_path: str, scale: float):
    import trimesh

    root = ET.parse(urdf_path).getroot()
    visual = root.find("link/visual")
    mesh_el = None if visual is None else visual.find("geometry/mesh")
    if mesh_el is None:
        raise ValueError(f"{urdf_path}: the first link has no visual mesh (the object's true surface)")
    path = Path(mesh_el.get("filename", ""))
    if not path.is_absolute():
        path = Path(urdf_path).parent / path
    if not path.is_file():
        raise FileNotFoundError(f"{urdf_path}: visual mesh {path} is missing")
    mesh = trimesh.load(str(path), force="mesh", process=True)
    origin = visual.find("origin")
    T = np.eye(4)
    if origin is not None:
        T[:3, :3] = _rpy_matrix(_floats(origin.get("rpy"), 3, 0.0))
        T[:3, 3] = _floats(origin.get("xyz"), 3, 0.0)
    S = np.diag([*(_floats(mesh_el.get("scale"), 3, 1.0) * scale), 1.0])
    mesh.apply_transform(T @ S)  # scale the file's coordinates, then place them by the visual origin
    return mesh


def link_mesh(urdf_path: str, scale: float = 1.0):
    """The object's true surface (first visual mesh of the URDF) in its link frame, at ``globalScaling`` ``scale``.

    A copy of a cached mesh: the caller may transform it freely.
    """
    mesh = _link_mesh(str(urdf_path), float(scale))
    return mesh.copy()


def link_pose(client: int, body: int) -> np.ndarray:
    """World-from-link 4x4 pose of a single-link body (PyBullet's base pose is at the inertial frame)."""
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    com_in_link = pose_matrix(np.array(info[3]), np.array(info[4]))
    return pose_matrix(np.array(pos), np.array(orn)) @ invert(com_in_link)


def body_mesh(client: int, body: int, urdf_path: str, scale: float = 1.0):
    """The true surface of a loaded object body, in the world frame where it lies now."""
    mesh = link_mesh(urdf_path, scale)
    mesh.apply_transform(link_pose(client, body))
    return mesh


__all__ = ["link_mesh", "link_pose", "body_mesh"]
