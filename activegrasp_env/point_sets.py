"""The grasp model's input rule, shared by the Gaussian map (test time) and the grasp data (training time).

The model sees ``num_points`` target points and ``num_points`` background points, both in the world frame:
the target points, and the background points within ``background_radius`` of the target points' centre,
each down-sampled by farthest point sampling (FPS). Keeping one rule in one place is what makes the
training inputs look like the test inputs. Simulator-free (numpy, and numba for the FPS kernel), part of the public API.
"""
from __future__ import annotations

import numpy as np
from numba import njit

NUM_POINTS = 512
"""Points per set (target, background)."""
BACKGROUND_RADIUS = 0.15
"""Background points are taken within this distance (m) of the target centre."""


def farthest_point_sampling(points: np.ndarray, k: int) -> np.ndarray:
    """``min(k, N)`` distinct indices by FPS, starting at the point nearest the centroid (ties: first).

    A picked point is never picked again, even when every point left coincides with a picked one (duplicate
    points, e.g. Gaussians cloned by densification that never moved apart): then the first unpicked point is next.

    Compiled (numba); :func:`farthest_point_sampling_reference` is the plain-numpy statement of the same rule,
    and the two give identical indices (same float64 operations in the same order; tested).
    """
    pts, m = _fps_args(points, k)
    start = int(np.argmin(((pts - pts.mean(0)) ** 2).sum(1)))
    return _fps_kernel(np.ascontiguousarray(pts), start, m)


def farthest_point_sampling_reference(points: np.ndarray, k: int) -> np.ndarray:
    """The FPS rule in plain numpy (slow: one pass over all points per pick); the reference for the kernel."""
    pts, m = _fps_args(points, k)
    cur = int(np.argmin(((pts - pts.mean(0)) ** 2).sum(1)))
    out = np.empty(m, dtype=np.int64)
    dist = np.full(len(pts), np.inf)
    for i in range(m):
        out[i] = cur
        dist = np.minimum(dist, ((pts - pts[cur]) ** 2).sum(1))
        dist[out[: i + 1]] = -1.0  # picked: below every distance, so argmax returns an unpicked point
        cur = int(np.argmax(dist))
    return out


def _fps_args(points, k: int) -> tuple[np.ndarray, int]:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError("farthest point sampling needs at least one point")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    return pts, min(int(k), len(pts))


@njit(cache=True)
def _fps_kernel(pts, start, m):  # pragma: no cover - compiled
    n = pts.shape[0]
    out = np.empty(m, dtype=np.int64)
    dist = np.full(n, np.inf)
    cur = start
    for i in range(m):
        out[i] = cur
        dist[cur] = -1.0  # picked: below every distance (0 for duplicates), so never the maximum again
        cx, cy, cz = pts[cur, 0], pts[cur, 1], pts[cur, 2]
        best, arg = -1.0, 0
        for j in range(n):
            dx, dy, dz = pts[j, 0] - cx, pts[j, 1] - cy, pts[j, 2] - cz
            d = dx * dx + dy * dy + dz * dz  # numpy's ((p - c) ** 2).sum(1): the same three terms, left to right
            if d < dist[j]:
                dist[j] = d
            if dist[j] > best:  # strict: the first maximum, as np.argmax
                best, arg = dist[j], j
        cur = arg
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
