"""The friction-cone check of a grasp on the observed target surface (an optional post-step of a grasp policy).

A parallel-jaw grasp holds by friction only if, where each finger first meets the object, the surface normal lies
within the friction cone around the closing direction: an angle below ``atan(mu)``. On 50 benchmark drops of
``random+ebm-centred`` (``experiments/drop_anatomy``), 33 closed on a surface tilted past that cone (measured on
the objects' true surfaces); measured the same way on the points the two views saw, an angle over the cone
flagged 49 of the 50 drops and 63 of 104 successes. :func:`contact_angles` is that measurement, on observations
only:

* the observed target surface (:func:`observed_surface`): the views' target pixels unprojected, voxel means at
  ``voxel``, normals by PCA of ``neighbours`` neighbours turned toward the cameras;
* per grasp, in its frame (x across the fingers, y the closing direction, z the approach): the surface points in
  the volume the pads sweep (``|x| <= finger_half_x``, ``|y| <= width / 2``, z in ``pad_z``); if at least
  ``min_points``, each finger's first contact is the band of points within ``band`` of the outermost one on its
  side, and its angle is between the band's mean normal and the direction that finger faces;
* the grasp's angle is the larger of the two; NaN if the pads sweep fewer than ``min_points`` observed points.

The threshold is the physics, not a fit: PyBullet multiplies the pad's friction (1.0) and the object's (0.9), so
``max_angle`` defaults to ``atan(0.9)`` = 42.0 degrees. A policy ranks the grasps over it after every other grasp
(:class:`~policies.grasping.ebm.policy.EBMGraspPolicy`, ``contact_check``; grasp policy ``ebm-cone``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .centring import CentringConfig

_FINGERS = CentringConfig()


@dataclass(frozen=True)
class ContactCheckConfig:
    """How the observed contact angle is measured and where a grasp is ranked last."""

    max_angle: float = math.degrees(math.atan(0.9))
    """Degrees: a grasp whose contact angle exceeds this is ranked after every grasp that does not (the friction
    cone of the simulator's pad-object friction, 1.0 x 0.9)."""
    voxel: float = 0.003
    """Voxel (m) of the observed target points' means before normals are estimated."""
    neighbours: int = 16
    """Neighbours in the PCA of each point's normal."""
    band: float = 0.003
    """A finger's first contact: the points within this distance (m) along y of its side's outermost point."""
    min_points: int = 5
    """Fewer observed target points than this between the pads: no angle (NaN) and no demotion."""
    finger_half_x: float = _FINGERS.finger_size[0]
    """Half-width (m) of a finger pad across the fingers (grasp x)."""
    pad_z: tuple[float, float] = _FINGERS.pad_z
    """The pads' span along the approach, grasp frame (m)."""

    def __post_init__(self):
        if not (0 < self.max_angle <= 90):
            raise ValueError(f"ContactCheckConfig.max_angle must be in (0, 90] degrees, got {self.max_angle!r}")
        if not (self.voxel > 0 and self.band > 0 and self.finger_half_x > 0):
            raise ValueError(f"ContactCheckConfig needs voxel, band and finger_half_x > 0: {self}")
        if not (self.neighbours >= 3 and self.min_points >= 2):
            raise ValueError(f"ContactCheckConfig needs neighbours >= 3 and min_points >= 2: {self}")
        if not (len(self.pad_z) == 2 and self.pad_z[0] < self.pad_z[1]):
            raise ValueError(f"ContactCheckConfig.pad_z must be (low, high) with low < high, got {self.pad_z!r}")


def observed_surface(views: Sequence, cfg: ContactCheckConfig = ContactCheckConfig()) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3), unit normals (N, 3)) of the target surface the ``views`` saw (world frame)."""
    from policies.perception.pointcloud import estimate_normals, view_points, voxel_downsample

    tgt, dirs, _, _ = view_points(views)
    if len(tgt) < 3:
        return np.zeros((0, 3)), np.zeros((0, 3))
    pts, d = voxel_downsample(tgt, cfg.voxel, dirs)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    if len(pts) < 3:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return pts, estimate_normals(pts, d, cfg.neighbours)


def contact_angles(T: np.ndarray, width: np.ndarray, points: np.ndarray, normals: np.ndarray,
                   cfg: ContactCheckConfig = ContactCheckConfig()) -> np.ndarray:
    """(G,) degrees: the larger finger contact angle of grasps ``T`` (G, 4, 4) world-from-grasp, openings
    ``width`` (G,), on the surface ``points`` / ``normals`` (N, 3); NaN where the pads sweep too few points."""
    T = np.asarray(T, dtype=np.float64)
    width = np.asarray(width, dtype=np.float64).reshape(-1)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or width.shape != (len(T),):
        raise ValueError(f"contact_angles needs T (G, 4, 4) and width (G,), got {T.shape} and {width.shape}")
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if len(points) != len(normals):
        raise ValueError(f"contact_angles needs as many normals as points, got {len(normals)} and {len(points)}")
    out = np.full(len(T), np.nan)
    if not len(points):
        return out
    unit = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    for g in range(len(T)):
        R, t = T[g, :3, :3], T[g, :3, 3]
        p = (points - t) @ R
        pad = (np.abs(p[:, 0]) <= cfg.finger_half_x) & (np.abs(p[:, 1]) <= width[g] / 2) \
            & (p[:, 2] >= cfg.pad_z[0]) & (p[:, 2] <= cfg.pad_z[1])
        if pad.sum() < cfg.min_points:
            continue
        y = p[pad, 1]
        n = unit[pad] @ R  # normals in the grasp frame
        worst = 0.0
        # the +y finger closes along -y onto normals pointing +y; the -y finger the reverse
        for side, sign in ((y >= y.max() - cfg.band, 1.0), (y <= y.min() + cfg.band, -1.0)):
            m = n[side].mean(axis=0)
            c = sign * m[1] / max(np.linalg.norm(m), 1e-12)
            worst = max(worst, math.degrees(math.acos(min(1.0, max(-1.0, c)))))
        out[g] = worst
    return out


def over_cone(T: np.ndarray, width: np.ndarray, surface: tuple[np.ndarray, np.ndarray],
              cfg: ContactCheckConfig = ContactCheckConfig()) -> np.ndarray:
    """(G,) bool: grasps whose observed contact angle exceeds ``cfg.max_angle`` (NaN angles are not flagged)."""
    a = contact_angles(T, width, surface[0], surface[1], cfg)
    return np.nan_to_num(a, nan=0.0) > cfg.max_angle


__all__ = ["ContactCheckConfig", "contact_angles", "observed_surface", "over_cone"]
