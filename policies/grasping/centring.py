"""Centring grasps on the observed target points between the fingers (an optional post-step of a grasp policy).

A parallel-jaw grasp whose fingers land off the middle of what they close on tends to slip: on a can, a chord
instead of a diameter; on a box, its edge. :func:`centre_grasps` moves each grasp, in its own frame, to the middle
of the target points that lie in the region the closing fingers sweep:

* the grasp frame's y axis is the closing direction, z the approach, x the third axis (the fingers' width);
* the swept region: ``|y| <= width / 2``, ``z`` within the finger pads' span ``pad_z``, ``|x| <= window``;
* the new centre, along x and along y: the midrange ``(min + max) / 2`` of the points in that region (the
  midrange, not the mean: a view sees one side of an object, so its points are denser there);
* repeated ``iterations`` times (a shift changes which points are in the window), each shift at most
  ``max_shift``, the total at most ``max_shift`` too; grasps with fewer than ``min_points`` points in the region
  stay where they are. Orientation and opening never change.

Observations only: the points are the policy's input (what the camera saw of the target).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class CentringConfig:
    """Where the fingers sweep and how far a grasp may move."""

    window: float = 0.05
    """Half-width (m) along the grasp's x axis of the region whose points are centred (wider than most objects'
    radius, so one pass finds a small object's whole extent; on a long object both ends are clipped alike)."""
    pad_z: tuple[float, float] = (-0.04, 0.01)
    """The finger pads' span along the approach, grasp frame (m; the grasp point is between the fingertips)."""
    max_shift: float = 0.03
    """Largest total move of a grasp (m)."""
    min_points: int = 8
    """Fewer target points than this in the region: the grasp is left as it is."""
    iterations: int = 4
    """Re-centring passes."""
    demote_collisions: bool = True
    """A policy ranks a moved grasp whose open fingers hold more observed points (target or not) than before the
    move after every other grasp (:func:`finger_hits`): in clutter a move can put a finger into a neighbour."""
    finger_tolerance: int = 2
    """With ``demote_collisions``, a grasp whose open fingers hold more observed points than this is ranked last."""
    demote_drop: float = 0.005
    """With ``demote_collisions``, a grasp the move took more than this (m) down in the world's z is ranked last
    too: the table under a grasp is seen too sparsely for :func:`finger_hits`, and a lower grasp is what the
    planner then rejects (in clutter, 2 of 24 YCB trials lost every row that way)."""
    obstacle_radius: float = 0.2
    """:func:`nearby_points`: the views' points within this distance (m) of the target's centroid are checked."""
    max_obstacle_points: int = 20000
    """:func:`nearby_points` keeps at most this many (an evenly strided subset, deterministic)."""
    finger_size: tuple[float, float] = (0.01, 0.02)
    """Half-width along x and thickness along y (m) of a finger, for :func:`finger_hits`."""
    axes: tuple[int, ...] = (0,)
    """Grasp-frame axes to centre along: 0 = x (across the fingers), 1 = y (the closing direction). x alone is the
    default: on 40 validation trials it beat x and y (34 vs 32 of 40 successes, the shipped ``ebm`` 28)."""

    def __post_init__(self):
        if not (self.window > 0 and self.max_shift >= 0 and self.min_points >= 1 and self.iterations >= 0):
            raise ValueError(f"CentringConfig needs window > 0, max_shift >= 0, min_points >= 1, iterations >= 0: {self}")
        if not (len(self.pad_z) == 2 and self.pad_z[0] < self.pad_z[1]):
            raise ValueError(f"CentringConfig.pad_z must be (low, high) with low < high, got {self.pad_z!r}")
        if not self.axes or any(a not in (0, 1) for a in self.axes):
            raise ValueError(f"CentringConfig.axes must be a non-empty subset of (0, 1) (x, y), got {self.axes!r}")


def centre_grasps(T: "torch.Tensor", width: "torch.Tensor", target_points: "torch.Tensor",
                  cfg: CentringConfig = CentringConfig()) -> "torch.Tensor":
    """Grasps ``T`` (G, 4, 4) (world from grasp) with openings ``width`` (G,), moved to the middle of the
    ``target_points`` (M, 3) they would close on; a new (G, 4, 4) tensor (rotation unchanged)."""
    import torch

    with torch.no_grad():
        return _centre(torch, T, width, target_points, cfg)


def _centre(torch, T, width, target_points, cfg: CentringConfig):
    if T.dim() != 3 or T.shape[-2:] != (4, 4) or width.shape != T.shape[:1]:
        raise ValueError(f"centre_grasps needs T (G, 4, 4) and width (G,), got {tuple(T.shape)} and {tuple(width.shape)}")
    if target_points.dim() != 2 or target_points.shape[-1] != 3:
        raise ValueError(f"centre_grasps needs target_points (M, 3), got {tuple(target_points.shape)}")
    R, t0 = T[:, :3, :3], T[:, :3, 3]
    total = torch.zeros_like(t0)  # the move so far, grasp frame
    local0 = (target_points[None] - t0[:, None]) @ R  # (G, M, 3): points in each grasp's frame
    for _ in range(cfg.iterations):
        p = local0 - total[:, None]
        inside = (p[..., 2] >= cfg.pad_z[0]) & (p[..., 2] <= cfg.pad_z[1])
        inside &= p[..., 1].abs() <= width[:, None] / 2
        inside &= p[..., 0].abs() <= cfg.window
        enough = inside.sum(1) >= cfg.min_points
        step = torch.zeros_like(total)
        for a in cfg.axes:
            v = p[..., a]
            hi = torch.where(inside, v, torch.full_like(v, -float("inf"))).max(1).values
            lo = torch.where(inside, v, torch.full_like(v, float("inf"))).min(1).values
            mid = torch.where(enough, (hi + lo) / 2, torch.zeros_like(hi))
            step[:, a] = mid.clamp(-cfg.max_shift, cfg.max_shift)
        new = total + step
        n = new.norm(dim=1, keepdim=True)
        total = torch.where(n > cfg.max_shift, new * (cfg.max_shift / n.clamp_min(1e-12)), new)
    out = T.clone()
    out[:, :3, 3] = t0 + (R @ total[..., None])[..., 0]
    return out


def finger_hits(T: "torch.Tensor", width: "torch.Tensor", points: "torch.Tensor",
                cfg: CentringConfig = CentringConfig()) -> "torch.Tensor":
    """(G,) how many of ``points`` (M, 3) lie inside the two open fingers of grasps ``T`` (G, 4, 4), ``width`` (G,):
    boxes ``finger_size`` beside the opening, along the pads' span ``pad_z``."""
    import torch

    with torch.no_grad():
        p = (points[None] - T[:, None, :3, 3]) @ T[:, :3, :3]
        y = p[..., 1].abs() - width[:, None] / 2
        return ((p[..., 0].abs() <= cfg.finger_size[0]) & (y >= 0) & (y <= cfg.finger_size[1])
                & (p[..., 2] >= cfg.pad_z[0]) & (p[..., 2] <= cfg.pad_z[1])).sum(1)


def demoted(before: "torch.Tensor", after: "torch.Tensor", width: "torch.Tensor", points: "torch.Tensor",
            cfg: CentringConfig = CentringConfig()) -> "torch.Tensor":
    """(G,) which moved grasps ``after`` (G, 4, 4) (centred from ``before``) to rank last: more than
    ``finger_tolerance`` of ``points`` inside their open fingers, or more than ``demote_drop`` lower."""
    return ((before[:, 2, 3] - after[:, 2, 3]) > cfg.demote_drop) | (finger_hits(after, width, points, cfg) > cfg.finger_tolerance)


def nearby_points(points, centre, cfg: CentringConfig = CentringConfig()):
    """The (K, 3) rows of ``points`` (N, 3) within ``obstacle_radius`` of ``centre``, at most ``max_obstacle_points``
    of them (every k-th): the dense cloud :func:`finger_hits` needs (the model's 1024 input points are too sparse
    to see a neighbour between two fingers)."""
    import numpy as np

    pts = np.asarray(points, np.float32)
    near = pts[np.linalg.norm(pts - np.asarray(centre, np.float32), axis=1) <= cfg.obstacle_radius]
    step = max(1, -(-len(near) // cfg.max_obstacle_points))
    return near[::step]
