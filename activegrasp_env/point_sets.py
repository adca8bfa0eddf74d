"""The grasp model's input rule, shared by the Gaussian map (test time) and the grasp data (training time).

The model sees ``num_points`` target points and ``num_points`` background points, both in the world frame:
the target points, and the background points within ``background_radius`` of the target points' centre,
each down-sampled by farthest point sampling (FPS). Keeping one rule in one place is what makes the
training inputs look like the test inputs. Simulator-free (numpy only), part of the public API.
"""
from __future__ import annotations

import numpy as np

NUM_POINTS = 512
"""Points per set (target, background)."""
BACKGROUND_RADIUS = 0.15
"""Background points are taken within this distance (m) of the target centre."""


def farthest_point_sampling(points: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``min(k, N)`` points by FPS, starting at the point nearest the centroid (ties: first)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        raise ValueError("farthest point sampling needs at least one point")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    cur = int(np.argmin(((pts - pts.mean(0)) ** 2).sum(1)))
    m = min(k, n)
    out = np.empty(m, dtype=np.int64)
    dist = np.full(n, np.inf)
    for i in range(m):
        out[i] = cur
        dist = np.minimum(dist, ((pts - pts[cur]) ** 2).sum(1))
        cur = int(np.argmax(dist))
    return out


def fps_exact(points: np.ndarray, k: int) -> np.ndarray:
    """Exactly ``k`` indices: FPS, and with fewer than ``k`` points all of them in FPS order, repeated cyclically."""
    order = farthest_point_sampling(points, k)
    if len(order) < k:
        order = order[np.arange(k) % len(order)]
    return order


def within_radius(points: np.ndarray, centre: np.ndarray, radius: float = BACKGROUND_RADIUS) -> np.ndarray:
    """Boolean mask of the points within ``radius`` of ``centre``."""
    return np.linalg.norm(np.asarray(points, dtype=np.float64) - np.asarray(centre, dtype=np.float64), axis=1) <= radius


def model_input_points(target: np.ndarray, background: np.ndarray, num_points: int = NUM_POINTS,
                       background_radius: float = BACKGROUND_RADIUS) -> np.ndarray:
    """(2 * num_points, 4) rows ``[x y z l]`` (l = 1 target, 0 background) from world-frame point clouds.

    Raises ValueError without target points; without background points within the radius, the nearest
    ``num_points`` background points are used (the Gaussian map's fallback), and with none at all the
    background half repeats the target's centre with l = 0.
    """
    tgt = np.asarray(target, dtype=np.float64).reshape(-1, 3)
    bg = np.asarray(background, dtype=np.float64).reshape(-1, 3)
    if len(tgt) == 0:
        raise ValueError("no target points: the target is not visible in any view")
    centre = tgt.mean(0)
    near = bg[within_radius(bg, centre, background_radius)] if len(bg) else bg
    if len(near) == 0 and len(bg) > 0:
        near = bg[np.argsort(np.linalg.norm(bg - centre, axis=1), kind="stable")[:num_points]]
    fg = tgt[fps_exact(tgt, num_points)]
    bgs = near[fps_exact(near, num_points)] if len(near) else np.repeat(centre[None], num_points, axis=0)
    out = np.zeros((2 * num_points, 4))
    out[:num_points, :3], out[:num_points, 3] = fg, 1.0
    out[num_points:, :3] = bgs
    return out
