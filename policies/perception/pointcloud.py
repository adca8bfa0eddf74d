"""Point-cloud helpers shared by the policies: fused points of RGB-D views, voxel means, normals, box distances.

The unprojection itself has one home, :func:`activegrasp_env.types.unproject` (the public convention).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from activegrasp_env.types import RGBDView, unproject


def view_points(views: Sequence[RGBDView]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate the views; (target points, their unit directions to the camera, scene points, camera centres)."""
    tgt, tdir, scn, cams = [], [], [], []
    for i, v in enumerate(views):
        depth = np.asarray(getattr(v, "depth", None))
        mask = np.asarray(getattr(v, "target_mask", None))
        pose = np.asarray(getattr(v, "pose", None), dtype=np.float64)
        k = getattr(v, "intrinsics", None)
        if depth.ndim != 2:
            raise ValueError(f"view {i}: depth must be a (H, W) array, got shape {depth.shape}")
        if mask.shape != depth.shape:
            raise ValueError(f"view {i}: target_mask shape {mask.shape} differs from depth shape {depth.shape}")
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"view {i}: pose must be a finite 4x4 world-from-camera matrix, got shape {pose.shape}")
        if k is None or (k.height, k.width) != depth.shape:
            raise ValueError(f"view {i}: intrinsics must describe a {depth.shape[1]}x{depth.shape[0]} image")
        valid = np.isfinite(depth) & (depth > 0)
        pw = unproject(depth, k, pose, valid)
        is_t = mask[valid].astype(bool)
        cam = pose[:3, 3]
        tp = pw[is_t]
        dirs = cam - tp
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        tgt.append(tp)
        tdir.append(dirs)
        scn.append(pw[~is_t])
        cams.append(cam)
    return np.concatenate(tgt), np.concatenate(tdir), np.concatenate(scn), np.array(cams)


def voxel_downsample(points: np.ndarray, voxel: float, extra: np.ndarray | None = None):
    """Mean of the points (and of ``extra`` rows, e.g. view directions) in each occupied voxel."""
    if len(points) == 0:
        return points if extra is None else (points, extra)
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)

    def mean(a: np.ndarray) -> np.ndarray:
        out = np.zeros((len(counts), a.shape[1]))
        np.add.at(out, inv, a)
        return out / counts[:, None]

    pts = mean(points)
    if extra is None:
        return pts
    return pts, mean(extra)


def estimate_normals(points: np.ndarray, view_dirs: np.ndarray, k: int) -> np.ndarray:
    """(N, 3) unit normals by PCA of the k nearest neighbours, flipped toward ``view_dirs`` (point-to-camera)."""
    n = len(points)
    k = min(k, n)
    _, idx = cKDTree(points).query(points, k=k)
    idx = np.asarray(idx).reshape(n, k)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    flip = np.einsum("ni,ni->n", normals, view_dirs) < 0
    normals[flip] *= -1
    return normals


def box_sq_distance(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Squared distance from points q (..., 3) to the axis-aligned box [lo, hi] (0 inside); lo/hi broadcast."""
    gap = np.maximum(np.maximum(lo - q, q - hi), 0.0)
    return np.einsum("...i,...i->...", gap, gap)
