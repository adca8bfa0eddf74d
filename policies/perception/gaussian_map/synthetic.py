"""Synthetic RGB-D views of an analytic tabletop scene (numpy ray casting), for tests and benchmarks.

The scene: a textured table square (z = 0, |x|, |y| < table_half), a red target sphere and two
distractor spheres resting on it. Views follow the public ``RGBDView`` conventions exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from activegrasp_env.types import CameraIntrinsics, RGBDView
from activegrasp_env.geometry import look_at  # noqa: F401  (re-exported for the tests and benchmarks)


@dataclass(frozen=True)
class Sphere:
    """A coloured sphere."""

    centre: tuple[float, float, float]
    radius: float
    color: tuple[float, float, float]


TARGET = Sphere((0.0, 0.0, 0.04), 0.04, (0.85, 0.15, 0.1))
"""The target sphere (index 0 of ``DEFAULT_SPHERES``)."""
DEFAULT_SPHERES = (
    TARGET,
    Sphere((0.10, 0.04, 0.03), 0.03, (0.1, 0.3, 0.85)),
    Sphere((-0.06, -0.09, 0.035), 0.035, (0.2, 0.75, 0.25)),
)


def orbit_poses(n: int, radius: float = 0.4, height: float = 0.3, phase: float = 0.0,
                target: tuple[float, float, float] = (0.0, 0.0, 0.03)) -> list[np.ndarray]:
    """``n`` camera poses on a horizontal circle around ``target``, all looking at it."""
    out = []
    for i in range(n):
        a = phase + 2 * np.pi * i / max(n, 1)
        eye = np.array([radius * np.cos(a), radius * np.sin(a), height]) + np.array(target) * [1, 1, 0]
        out.append(look_at(eye, np.array(target)))
    return out


def render_scene(
    pose: np.ndarray,
    intrinsics: CameraIntrinsics,
    spheres: tuple[Sphere, ...] = DEFAULT_SPHERES,
    table_half: float = 0.3,
    target_index: int = 0,
) -> RGBDView:
    """Ray-cast the analytic scene from ``pose`` (world-from-camera, OpenCV)."""
    k = intrinsics
    vv, uu = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
    dirs_c = np.stack([(uu + 0.5 - k.cx) / k.fx, (vv + 0.5 - k.cy) / k.fy, np.ones_like(uu)], -1)  # z = 1
    r, o = pose[:3, :3], pose[:3, 3]
    dirs = dirs_c @ r.T  # world direction per unit camera-z
    best = np.full(uu.shape, np.inf)
    color = np.zeros(uu.shape + (3,))
    label = np.full(uu.shape, -1)
    # table plane z = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[2] / dirs[..., 2]
    hit = o[None, None] + t[..., None] * dirs
    ok = (t > 0) & (np.abs(hit[..., 0]) < table_half) & (np.abs(hit[..., 1]) < table_half)
    checker = ((np.floor(hit[..., 0] / 0.05) + np.floor(hit[..., 1] / 0.05)) % 2 == 0)
    tcol = np.where(checker[..., None], [0.75, 0.7, 0.6], [0.45, 0.4, 0.35])
    best = np.where(ok, t, best)
    color = np.where(ok[..., None], tcol, color)
    for i, s in enumerate(spheres):
        c = np.asarray(s.centre)
        oc = o - c
        a = np.einsum("hwi,hwi->hw", dirs, dirs)
        b = 2 * np.einsum("hwi,i->hw", dirs, oc)
        cc = oc @ oc - s.radius**2
        disc = b * b - 4 * a * cc
        with np.errstate(invalid="ignore"):
            ts = (-b - np.sqrt(disc)) / (2 * a)
        ok = (disc > 0) & (ts > 0) & (ts < best)
        p = o[None, None] + ts[..., None] * dirs
        nrm = (p - c) / s.radius
        shade = 0.55 + 0.45 * np.clip(nrm[..., 2], -1, 1)
        best = np.where(ok, ts, best)
        color = np.where(ok[..., None], np.asarray(s.color) * shade[..., None], color)
        label = np.where(ok, i, label)
    rgb = (np.clip(color, 0, 1) * 255 + 0.5).astype(np.uint8)
    return RGBDView(rgb=rgb, depth=best.astype(np.float32), target_mask=label == target_index,
                    pose=np.asarray(pose, dtype=np.float64), intrinsics=k)
