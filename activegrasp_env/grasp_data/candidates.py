"""Grasp candidates on an object's true surface: antipodal pairs by ray casting, hard and easy negatives.

Grasp rows follow the public convention (:mod:`activegrasp_env.types`): ``[x y z qx qy qz qw width]``, the
grasp frame's +z is the approach direction, its y axis the closing direction, the position the point midway
between the fingertips.

* **Antipodal** (:func:`antipodal_candidates`): a surface point p1 with outward normal n1 is cast along -n1
  through the mesh; the exit point p2 closes the pair if its normal lies within ``cone_deg`` of -(-n1), i.e.
  the two contact normals oppose each other. The closing axis is p1 -> p2, the approach a random direction
  perpendicular to it (never from below the table), the centre the pair midpoint pushed a random depth along
  the approach, the fingers opened a random margin beyond the pair's width, and a random 180-degree flip
  about the approach (which finger goes where).
* **Hard negatives** (:func:`perturbed`): copies of given grasps moved by a few centimetres and turned by a
  few tens of degrees: close to good grasps, often failing.
* **Easy negatives** (:func:`random_near`): random poses in the object's bounding box grown by a margin.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import matrices_to_quats
from ..hand_driver import MAX_WIDTH


@dataclass(frozen=True)
class CandidateConfig:
    """How grasp candidates are sampled on the target's true surface."""

    antipodal: int = 96
    """Antipodal candidates per scene."""
    hard_negatives: int = 32
    """Perturbed copies of the scene's successful candidates (of any antipodal ones when none succeeded)."""
    easy_negatives: int = 8
    """Random poses near the target."""
    cone_deg: float = 20.0
    """Largest angle between the two contact normals' opposition and the closing axis, degrees."""
    max_pair_width: float = 0.09
    """Pairs wider than this (m) are dropped; those between 8 cm and this are kept (they never succeed)."""
    min_contact_height: float = 0.005
    """Pairs with a contact lower than this (m) above the table are dropped: no finger reaches a point where
    the object rests on the table (for a flat object, half the pairs are top-to-bottom through its base)."""
    min_pair_width: float = 0.004
    """Pairs narrower than this (m) are dropped (a sheet the fingers cannot find)."""
    opening_margin: tuple[float, float] = (0.01, 0.03)
    """The fingers open this much (m, uniform) beyond the pair's width, capped at the hand's 8 cm."""
    depth_range: tuple[float, float] = (-0.015, 0.02)
    """Shift of the grasp centre from the pair midpoint along the approach (m, uniform; > 0 is deeper)."""
    max_approach_up: float = 0.2
    """Approach directions whose world z component exceeds this (coming from below the table) are redrawn."""
    top_down_fraction: float = 0.5
    """Fraction of approaches drawn near the most top-down direction perpendicular to the closing axis
    (turned by up to ``top_down_spread_deg``); the rest are uniform around it. Low objects are mostly
    reachable only from above."""
    top_down_spread_deg: float = 60.0
    """Approach directions whose world z component exceeds this (coming from below the table) are redrawn."""
    min_tip_height: float = 0.004
    """A top-down-ish candidate (approach z < -0.3) whose fingertips would end below this height (m) above
    the table is backed off along its approach until they clear it (at most ``max_back_off``): a flat object
    is grasped at its top, not through the table."""
    max_back_off: float = 0.03
    """Largest back-off (m) of the table clearance rule."""
    perturb_translation: float = 0.015
    """Hard negatives: standard deviation (m) of the position offset, per axis."""
    perturb_rotation_deg: float = 15.0
    """Hard negatives: standard deviation (degrees) of the rotation angle about a random axis."""
    near_margin: float = 0.05
    """Easy negatives: the target's bounding box is grown by this (m) on every side."""

    def __post_init__(self) -> None:
        if min(self.antipodal, self.hard_negatives, self.easy_negatives) < 0:
            raise ValueError("candidate counts must be >= 0")
        if not 0.0 < self.cone_deg < 90.0:
            raise ValueError(f"cone_deg must be in (0, 90), got {self.cone_deg}")


def _perpendicular_basis(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N, 3) spanning the plane perpendicular to each unit row of ``y``."""
    ref = np.where(np.abs(y[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    u = np.cross(y, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(y, u)


def _approaches(y: np.ndarray, rng: np.random.Generator, cfg: "CandidateConfig", tries: int = 8) -> np.ndarray:
    """A random approach perpendicular to each closing axis (see ``top_down_fraction``), redrawn (up to
    ``tries``) while it points up."""
    u, v = _perpendicular_basis(y)
    down = np.array([0.0, 0.0, -1.0])
    th_down = np.arctan2(v @ down, u @ down)  # the most top-down direction in each plane
    z = np.zeros_like(y)
    todo = np.ones(len(y), dtype=bool)
    max_up = cfg.max_approach_up
    for _ in range(tries):
        near = rng.random(len(y)) < cfg.top_down_fraction
        spread = np.radians(cfg.top_down_spread_deg)
        th = np.where(near, th_down + rng.uniform(-spread, spread, size=len(y)), rng.uniform(0.0, 2.0 * np.pi, size=len(y)))
        cand = np.cos(th)[:, None] * u + np.sin(th)[:, None] * v
        z[todo] = cand[todo]
        todo &= z[:, 2] > max_up
        if not todo.any():
            break
    # Still pointing up: take the most downward approach in the plane.
    if todo.any():
        proj = down - (y[todo] @ down)[:, None] * y[todo]
        n = np.linalg.norm(proj, axis=1, keepdims=True)
        z[todo] = np.where(n > 1e-6, proj / np.maximum(n, 1e-12), u[todo])
    return z


def _rows(R: np.ndarray, centre: np.ndarray, width: np.ndarray) -> np.ndarray:
    return np.concatenate([centre, matrices_to_quats(R), width[:, None]], axis=1)


def frames(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(N, 3, 3) grasp rotations with closing axis ``y`` and approach ``z`` (orthonormalised on z)."""
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    y = y - np.einsum("ni,ni->n", y, z)[:, None] * z
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=2)


FINGER_TIP = 0.01
"""How far (m) the Panda's fingertips reach beyond the grasp centre along the approach."""
FINGER_HALF_DEPTH = 0.011
"""Half the finger's size (m) along the grasp x axis."""


def clear_table(R: np.ndarray, centre: np.ndarray, opening: np.ndarray, cfg: CandidateConfig) -> np.ndarray:
    """Centres backed off along top-down-ish approaches so the fingertips clear the table (see ``min_tip_height``)."""
    x, y, z = R[:, :, 0], R[:, :, 1], R[:, :, 2]
    lowest = centre[:, 2] + FINGER_TIP * z[:, 2] - np.abs(y[:, 2]) * opening / 2 - np.abs(x[:, 2]) * FINGER_HALF_DEPTH
    deficit = cfg.min_tip_height - lowest
    down = z[:, 2] < -0.3
    back = np.where(down & (deficit > 0), np.minimum(deficit / np.maximum(-z[:, 2], 1e-6), cfg.max_back_off), 0.0)
    return centre - back[:, None] * z


def antipodal_candidates(mesh, n: int, rng: np.random.Generator, cfg: CandidateConfig = CandidateConfig(),
                         max_rounds: int = 6) -> np.ndarray:
    """(M <= n, 8) antipodal grasp rows on a world-frame mesh (fewer only if the shape has too few pairs)."""
    import trimesh

    rows: list[np.ndarray] = []
    have, cos_cone = 0, np.cos(np.radians(cfg.cone_deg))
    for _ in range(max_rounds):
        if have >= n:
            break
        k = max(32, 3 * (n - have))
        pts, faces = trimesh.sample.sample_surface(mesh, k, seed=int(rng.integers(2**31)))
        n1 = mesh.face_normals[faces]
        origins = pts - 1e-4 * n1
        locs, ray_idx, tri = mesh.ray.intersects_location(origins, -n1, multiple_hits=False)
        if len(ray_idx) == 0:
            continue
        p1, p2, a = pts[ray_idx], locs, n1[ray_idx]
        n2 = mesh.face_normals[tri]
        d = p2 - p1
        w = np.linalg.norm(d, axis=1)
        ok = (w >= cfg.min_pair_width) & (w <= cfg.max_pair_width) & (np.einsum("ni,ni->n", n2, -a) >= cos_cone)
        ok &= np.minimum(p1[:, 2], p2[:, 2]) >= cfg.min_contact_height
        if not ok.any():
            continue
        p1, p2, w, y = p1[ok], p2[ok], w[ok], d[ok] / w[ok, None]
        y = np.where(rng.random(len(y))[:, None] < 0.5, y, -y)  # which finger goes where
        z = _approaches(y, rng, cfg)
        centre = (p1 + p2) / 2 + rng.uniform(*cfg.depth_range, size=len(y))[:, None] * z
        opening = np.minimum(w + rng.uniform(*cfg.opening_margin, size=len(y)), MAX_WIDTH)
        R = frames(y, z)
        rows.append(_rows(R, clear_table(R, centre, opening, cfg), opening))
        have += len(y)
    if not rows:
        return np.zeros((0, 8))
    out = np.concatenate(rows)
    return out[:n]


def _quats_to_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations of (N, 4) quaternions (x, y, z, w), normalised first."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


def _axis_angle(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    k = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    K = np.zeros((len(k), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - K.transpose(0, 2, 1)
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3)[None] + s * K + (1 - c) * (K @ K)


def perturbed(rows: np.ndarray, n: int, rng: np.random.Generator, cfg: CandidateConfig = CandidateConfig()) -> np.ndarray:
    """(n, 8) copies of randomly chosen ``rows``, moved and turned a little (hard negatives)."""
    if n == 0 or len(rows) == 0:
        return np.zeros((0, 8))
    src = rows[rng.integers(len(rows), size=n)]
    centre = src[:, :3] + rng.normal(scale=cfg.perturb_translation, size=(n, 3))
    turn = _axis_angle(rng.normal(size=(n, 3)), np.radians(rng.normal(scale=cfg.perturb_rotation_deg, size=n)))
    R = turn @ _quats_to_matrices(src[:, 3:7])
    return _rows(R, centre, src[:, 7].copy())


def random_near(bounds: np.ndarray, n: int, rng: np.random.Generator, cfg: CandidateConfig = CandidateConfig()) -> np.ndarray:
    """(n, 8) random grasps in the (2, 3) bounding box grown by ``near_margin``, approach not from below."""
    if n == 0:
        return np.zeros((0, 8))
    lo, hi = np.asarray(bounds)[0] - cfg.near_margin, np.asarray(bounds)[1] + cfg.near_margin
    lo = np.maximum(lo, [-np.inf, -np.inf, 0.0])
    centre = rng.uniform(lo, hi, size=(n, 3))
    R = _quats_to_matrices(rng.normal(size=(n, 4)))
    z = _approaches(R[:, :, 1], rng, cfg)
    return _rows(frames(R[:, :, 1], z), centre, np.full(n, MAX_WIDTH))
