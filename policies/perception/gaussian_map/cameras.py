"""Camera batches and RGB-D view checking / resampling for the Gaussian map.

Conventions are those of ``activegrasp_env.types``: poses are world-from-camera 4x4 matrices in the
OpenCV convention (x right, y down, z forward); pixel (u, v) has its centre at (u + 0.5, v + 0.5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from activegrasp_env.types import CameraIntrinsics, RGBDView


@dataclass
class Cameras:
    """A batch of V pinhole cameras sharing one image size."""

    world_from_cam: torch.Tensor
    """(V, 4, 4) world-from-camera poses (OpenCV convention)."""
    fx: torch.Tensor
    """(V,) focal lengths along x (pixels)."""
    fy: torch.Tensor
    """(V,) focal lengths along y (pixels)."""
    cx: torch.Tensor
    """(V,) principal points x (continuous pixel coordinates)."""
    cy: torch.Tensor
    """(V,) principal points y."""
    width: int
    height: int

    def __len__(self) -> int:
        return int(self.world_from_cam.shape[0])

    @staticmethod
    def from_poses(
        poses: np.ndarray | torch.Tensor | Sequence[np.ndarray],
        intrinsics: CameraIntrinsics,
        dtype: torch.dtype = torch.float32,
    ) -> "Cameras":
        """Cameras at ``poses`` ((V,4,4) or (4,4)) that all use ``intrinsics``."""
        if isinstance(poses, (list, tuple)):
            poses = np.stack([np.asarray(p, dtype=np.float64) for p in poses]) if len(poses) else np.zeros((0, 4, 4))
        p = torch.as_tensor(np.asarray(poses, dtype=np.float64) if not torch.is_tensor(poses) else poses)
        if p.ndim == 2:
            p = p[None]
        check_poses(p)
        v = p.shape[0]
        one = torch.ones(v, dtype=dtype)
        return Cameras(
            p.to(dtype), one * intrinsics.fx, one * intrinsics.fy, one * intrinsics.cx, one * intrinsics.cy,
            int(intrinsics.width), int(intrinsics.height),
        )

    @staticmethod
    def from_views(views: Sequence[RGBDView], dtype: torch.dtype = torch.float32) -> "Cameras":
        """Cameras of ``views`` (which must share an image size)."""
        if len(views) == 0:
            raise ValueError("need at least one view")
        sizes = {(v.intrinsics.width, v.intrinsics.height) for v in views}
        if len(sizes) != 1:
            raise ValueError(f"views in one batch must share an image size, got {sorted(sizes)}")
        p = torch.as_tensor(np.stack([np.asarray(v.pose, dtype=np.float64) for v in views]))
        check_poses(p)
        k = [v.intrinsics for v in views]
        t = lambda xs: torch.tensor(xs, dtype=dtype)  # noqa: E731
        return Cameras(
            p.to(dtype), t([i.fx for i in k]), t([i.fy for i in k]), t([i.cx for i in k]), t([i.cy for i in k]),
            int(k[0].width), int(k[0].height),
        )


def check_poses(p: torch.Tensor) -> None:
    """Raise ValueError unless ``p`` is a (V,4,4) stack of finite rigid transforms."""
    if p.ndim != 3 or p.shape[1:] != (4, 4):
        raise ValueError(f"camera poses must be (V, 4, 4) (or one (4, 4)), got shape {tuple(p.shape)}")
    if not torch.isfinite(p).all():
        raise ValueError("camera pose contains NaN or inf")
    if p.shape[0] == 0:
        return
    pd = p.double()
    r = pd[:, :3, :3]
    err = (r.transpose(1, 2) @ r - torch.eye(3, dtype=pd.dtype)).abs().amax()
    if err > 1e-3 or (torch.linalg.det(r) < 0).any():
        raise ValueError(f"camera pose rotation is not a proper rotation (orthonormality error {float(err):.2e})")
    if (pd[:, 3, :3].abs() > 1e-9).any() or ((pd[:, 3, 3] - 1).abs() > 1e-9).any():
        raise ValueError("camera pose last row must be [0, 0, 0, 1]")


def check_view(view: RGBDView) -> None:
    """Raise ValueError unless ``view`` has consistent shapes, dtypes and a finite pose."""
    k = view.intrinsics
    h, w = int(k.height), int(k.width)
    rgb, depth, mask = np.asarray(view.rgb), np.asarray(view.depth), np.asarray(view.target_mask)
    if rgb.shape != (h, w, 3):
        raise ValueError(f"rgb must be (H, W, 3) = ({h}, {w}, 3) per the intrinsics, got {rgb.shape}")
    if depth.shape != (h, w):
        raise ValueError(f"depth must be (H, W) = ({h}, {w}), got {depth.shape}")
    if mask.shape != (h, w):
        raise ValueError(f"target_mask must be (H, W) = ({h}, {w}), got {mask.shape}")
    if np.isnan(depth).any():
        raise ValueError("depth contains NaN (use inf for 'nothing hit')")
    if (depth <= 0).any():
        raise ValueError("depth must be positive (inf where nothing was hit)")
    if not all(math.isfinite(x) for x in (k.fx, k.fy, k.cx, k.cy)) or k.fx <= 0 or k.fy <= 0:
        raise ValueError(f"bad intrinsics {k}")
    check_poses(torch.as_tensor(np.asarray(view.pose, dtype=np.float64))[None])


def scaled_intrinsics(k: CameraIntrinsics, width: int) -> CameraIntrinsics:
    """Intrinsics of the same camera resampled to ``width`` pixels (height keeps the aspect ratio)."""
    if width < 1:
        raise ValueError(f"width must be positive, got {width}")
    height = max(1, int(round(k.height * width / k.width)))
    sx, sy = width / k.width, height / k.height
    return CameraIntrinsics(width, height, k.fx * sx, k.fy * sy, k.cx * sx, k.cy * sy)


def resample_view(view: RGBDView, width: int) -> RGBDView:
    """The view resampled to ``width`` by taking the source pixel under each new pixel centre."""
    check_view(view)
    k = view.intrinsics
    if width == k.width:
        return view
    k2 = scaled_intrinsics(k, width)
    cols = np.minimum(((np.arange(k2.width) + 0.5) * k.width / k2.width).astype(np.int64), k.width - 1)
    rows = np.minimum(((np.arange(k2.height) + 0.5) * k.height / k2.height).astype(np.int64), k.height - 1)
    sel = np.ix_(rows, cols)
    return RGBDView(
        rgb=np.ascontiguousarray(np.asarray(view.rgb)[sel]),
        depth=np.ascontiguousarray(np.asarray(view.depth, dtype=np.float32)[sel]),
        target_mask=np.ascontiguousarray(np.asarray(view.target_mask, dtype=bool)[sel]),
        pose=np.asarray(view.pose, dtype=np.float64).copy(),
        intrinsics=k2,
        renderer=view.renderer,
    )
