"""A small truncated signed distance field (TSDF) of RGB-D views, fused with plain numpy (observation-only).

The grid is an axis-aligned cube of ``resolution^3`` voxels, ``size`` metres on a side, its lower corner at
``origin``; voxel (i, j, k) has its centre at ``origin + (i + 0.5, j + 0.5, k + 0.5) * voxel_size``.
Conventions are those of :mod:`activegrasp_env.types` (world-from-camera OpenCV poses, pixel centres at
half-integers, depth = z along the optical axis, ``inf`` / 0 = no return).

Projective fusion (Curless and Levoy; what Open3D's TSDF volume does): every voxel centre ``x`` is moved into
the camera, ``p = R^T (x - t)``, projected to the pixel that contains it, ``u = floor(fx p_x / p_z + cx)``
(likewise v), and compared with that pixel's depth ``d``: the signed distance along the optical axis is
``sdf = d - p_z`` (positive in front of the surface, i.e. between camera and surface; negative behind it).
Voxels with ``sdf < -truncation`` (occluded) are left alone; the others receive ``min(1, sdf / truncation)``
in a running weighted average (weight 1 per view, capped at ``max_weight``). So free space seen in a view
reads +1, the band just in front of a surface (0, 1), the band just behind it (-1, 0), and a voxel no view
constrained stays *unobserved* (``weight == 0``; ``values()`` returns NaN there). Pixels without a return
(``inf``, 0 or NaN depth) update nothing: a missing return is not evidence of free space here.

Target labels: a voxel within the truncation band of a surface (``|sdf| <= truncation``) whose pixel lies in
the view's target mask counts a target vote, any other in-band voxel a non-target vote;
``target_probability()`` is their ratio (NaN where there is no vote).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from activegrasp_env.types import CameraIntrinsics, RGBDView


@dataclass(frozen=True)
class TSDFConfig:
    """Size and fusion settings of a :class:`TSDFVolume`."""

    size: float = 0.3
    """Edge length of the cube, metres (Breyer et al.: 0.3 m around the target)."""
    resolution: int = 40
    """Voxels per edge (Breyer et al.: 40, i.e. 7.5 mm voxels)."""
    truncation_voxels: float = 4.0
    """Truncation distance in voxels (4 x 7.5 mm = 3 cm by default)."""
    max_weight: float = 100.0
    """Cap of the per-voxel fusion weight (later views keep some influence)."""
    near: float = 0.0
    """Voxels closer to the camera than this (camera z, metres) are not updated by that view."""

    def __post_init__(self) -> None:
        if not self.size > 0 or self.resolution < 2 or not self.truncation_voxels > 0:
            raise ValueError(f"need size > 0, resolution >= 2, truncation_voxels > 0; got {self}")

    @property
    def voxel_size(self) -> float:
        """Edge of one voxel, metres."""
        return self.size / self.resolution

    @property
    def truncation(self) -> float:
        """Truncation distance, metres."""
        return self.truncation_voxels * self.voxel_size


class TSDFVolume:
    """A dense TSDF cube, fused incrementally from RGB-D views (see the module docstring)."""

    def __init__(self, origin, config: TSDFConfig = TSDFConfig()):
        self.config = config
        self.origin = np.asarray(origin, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(self.origin)):
            raise ValueError(f"origin must be finite, got {self.origin}")
        n = config.resolution
        self.tsdf = np.zeros((n, n, n), np.float32)
        """Fused truncated distance in [-1, 1] (meaningful where ``weight > 0``)."""
        self.weight = np.zeros((n, n, n), np.float32)
        """Fusion weight: 0 = unobserved."""
        self.target_votes = np.zeros((n, n, n), np.float32)
        self.band_votes = np.zeros((n, n, n), np.float32)
        self.num_views = 0
        c = (np.arange(n, dtype=np.float64) + 0.5) * config.voxel_size
        self._centres = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3) + self.origin

    @classmethod
    def centred(cls, centre, config: TSDFConfig = TSDFConfig()) -> "TSDFVolume":
        """A cube of ``config.size`` centred on ``centre``."""
        return cls(np.asarray(centre, dtype=np.float64) - config.size / 2.0, config)

    # ------------------------------------------------------------------ geometry
    @property
    def voxel_size(self) -> float:
        return self.config.voxel_size

    @property
    def resolution(self) -> int:
        return self.config.resolution

    @property
    def upper(self) -> np.ndarray:
        """Upper corner of the cube (world)."""
        return self.origin + self.config.size

    def voxel_centres(self) -> np.ndarray:
        """(n^3, 3) world centres in C order of (i, j, k)."""
        return self._centres

    def index_of(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((M, 3) int voxel indices, (M,) bool inside the grid) of world points."""
        idx = np.floor((np.asarray(points, dtype=np.float64) - self.origin) / self.voxel_size).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < self.resolution), axis=-1)
        return idx, inside

    # ------------------------------------------------------------------ fusion
    def integrate(self, depth: np.ndarray, intrinsics: CameraIntrinsics, pose: np.ndarray,
                  target_mask: np.ndarray | None = None) -> int:
        """Fuse one depth image (``(H, W)`` metric z-depth; world-from-camera ``pose``); returns the voxels updated."""
        cfg = self.config
        depth = np.asarray(depth, dtype=np.float64)
        h, w = depth.shape
        k = intrinsics
        if (k.width, k.height) != (w, h):
            raise ValueError(f"depth is {w}x{h} but the intrinsics are for {k.width}x{k.height}")
        T = np.asarray(pose, dtype=np.float64)
        p = (self._centres - T[:3, 3]) @ T[:3, :3]  # = R^T (x - t), row-wise
        z = p[:, 2]
        front = z > max(cfg.near, 1e-9)
        zs = np.where(front, z, 1.0)
        u = np.floor(k.fx * p[:, 0] / zs + k.cx)
        v = np.floor(k.fy * p[:, 1] / zs + k.cy)
        ok = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        sel = np.nonzero(ok)[0]
        ui, vi = u[sel].astype(np.int64), v[sel].astype(np.int64)
        d = depth[vi, ui]
        valid = np.isfinite(d) & (d > 0)
        sel, ui, vi, d = sel[valid], ui[valid], vi[valid], d[valid]
        sdf = d - z[sel]
        trunc = cfg.truncation
        upd = sdf >= -trunc
        sel, ui, vi, sdf = sel[upd], ui[upd], vi[upd], sdf[upd]
        val = np.minimum(1.0, sdf / trunc)
        flat_t, flat_w = self.tsdf.reshape(-1), self.weight.reshape(-1)
        w0 = flat_w[sel].astype(np.float64)
        flat_t[sel] = ((flat_t[sel] * w0 + val) / (w0 + 1.0)).astype(np.float32)
        flat_w[sel] = np.minimum(w0 + 1.0, cfg.max_weight).astype(np.float32)
        band = np.abs(sdf) <= trunc
        self.band_votes.reshape(-1)[sel[band]] += 1.0
        if target_mask is not None:
            tm = np.asarray(target_mask).astype(bool)
            if tm.shape != depth.shape:
                raise ValueError(f"target mask shape {tm.shape} != depth shape {depth.shape}")
            hit = band & tm[vi, ui]
            self.target_votes.reshape(-1)[sel[hit]] += 1.0
        self.num_views += 1
        return int(len(sel))

    def integrate_view(self, view: RGBDView) -> int:
        """Fuse an :class:`RGBDView` (depth, pose, intrinsics and target mask)."""
        return self.integrate(view.depth, view.intrinsics, view.pose, view.target_mask)

    # ------------------------------------------------------------------ queries
    @property
    def observed(self) -> np.ndarray:
        """(n, n, n) bool: some view constrained the voxel."""
        return self.weight > 0

    def values(self) -> np.ndarray:
        """(n, n, n) float32 TSDF with NaN at unobserved voxels."""
        return np.where(self.observed, self.tsdf, np.float32(np.nan))

    def target_probability(self) -> np.ndarray:
        """(n, n, n) fraction of in-band votes that were target pixels (NaN without votes)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.band_votes > 0, self.target_votes / np.maximum(self.band_votes, 1.0), np.nan)

    def surface_points(self, target_only: bool = False, threshold: float = 0.5) -> np.ndarray:
        """(M, 3) centres of the observed voxels within half a voxel of the zero level (``|tsdf| <= 0.5 /
        truncation_voxels``); ``target_only`` keeps those whose target probability is above ``threshold``."""
        keep = self.observed & (np.abs(self.tsdf) <= 0.5 / self.config.truncation_voxels)
        if target_only:
            with np.errstate(invalid="ignore"):
                keep &= self.target_probability() > threshold
        return self._centres[keep.reshape(-1)]
