"""Where an executed grasp's fingers close, measured on the objects' true surfaces (privileged; no simulator).

Grasp frame as everywhere in the package: x across the fingers, y the closing direction, z the approach; the
grasp point lies between the fingertips, the pads span ``PAD_Z`` along z (``CentringConfig.pad_z``) and are
``2 * FINGER_HALF_X`` wide along x. Points are sampled on each object's true surface (its URDF's visual mesh,
:func:`activegrasp_env.objects.meshes.body_mesh`) where it lies at the moment of the grasp decision.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from activegrasp_env.geometry import invert, pose_matrix
from policies.grasping.centring import CentringConfig

PAD_Z = CentringConfig().pad_z
"""(lo, hi) of the finger pads along the approach in the grasp frame (m)."""
FINGER_HALF_X = CentringConfig().finger_size[0]
"""Half-width of a finger pad along x (m)."""
FINGER_THICKNESS = CentringConfig().finger_size[1]
"""A finger's thickness along y (m): the open fingers occupy w/2 <= |y| <= w/2 + this."""
WINDOW_X = CentringConfig().window
"""Half-width along x of the slab whose target points say where the middle of what the fingers close on is."""
FRICTION = 0.9
"""Friction coefficient between a finger pad (1.0) and an object (0.9): PyBullet multiplies the two."""
MIN_POINTS = 5
"""Fewer target points than this between the pads: the pads close on nothing of the target."""
CONTACT_BAND = 0.003
"""A finger's first contact: the target's pad points within this distance (m) of its outermost one on that side."""
ALONE_MAX_MOVE = 0.01
"""A replay on the target alone is only compared when the target, resting alone, moved less than this (m)."""


@dataclass
class GraspGeometry:
    """What lies between the fingers of one grasp (lengths in metres, angles in degrees)."""

    pad_points: int
    """Target surface points inside the volume the pads sweep (``|x| <= FINGER_HALF_X``, ``|y| <= w/2``, z in
    ``PAD_Z``)."""
    window_points: int
    """Target points in the wider slab ``|x| <= WINDOW_X`` (same y and z): is the target beside the pads?"""
    beyond_points: int
    """Target points in the pads' column but beyond the fingertips (``z > PAD_Z[1]``, up to 5 cm): is it under them?"""
    x_offset: float
    """Distance along x from the grasp centre to the middle (midrange) of the target within the slab; NaN if none."""
    x_half: float
    """Half of the target's extent along x within the slab; NaN if none."""
    depth: float
    """How far the target reaches into the pads from the fingertips: ``clip(PAD_Z[1] - z_min, 0, pad span)``."""
    y_span: float
    """Extent along the closing axis of the target between the pads (what the fingers squeeze); 0 if none."""
    contact_angle: float
    """The larger of the two angles between a finger's closing direction and the mean surface normal where it
    first meets the target (the pad points within ``CONTACT_BAND`` of the outermost one on each side); over ``atan(FRICTION)`` the grip cannot hold by
    friction alone. NaN if the pads hold no target point."""
    neighbour_points: int
    """Other objects' surface points in the fingers' closing sweep (``|y| <= w/2 + FINGER_THICKNESS``)."""

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}


def grasp_matrix(row: np.ndarray) -> np.ndarray:
    """World-from-grasp 4x4 of a grasp row (x, y, z, qx, qy, qz, qw, width)."""
    row = np.asarray(row, dtype=np.float64)
    return pose_matrix(row[:3], row[3:7])


def to_grasp_frame(points: np.ndarray, world_from_grasp: np.ndarray) -> np.ndarray:
    T = invert(world_from_grasp)
    return points @ T[:3, :3].T + T[:3, 3]


def measure(row: np.ndarray, target: tuple[np.ndarray, np.ndarray], others: np.ndarray) -> GraspGeometry:
    """The geometry of grasp ``row`` given the target's surface ``(points, normals)`` (world) and the other
    objects' surface points (world)."""
    G = grasp_matrix(row)
    half_w = float(row[7]) / 2.0
    pts = to_grasp_frame(np.asarray(target[0], dtype=np.float64), G)
    normals = np.asarray(target[1], dtype=np.float64) @ G[:3, :3]  # world -> grasp frame (rotation only)
    x, y, z = pts.T
    in_y = np.abs(y) <= half_w
    in_z = (z >= PAD_Z[0]) & (z <= PAD_Z[1])
    column = in_y & (np.abs(x) <= FINGER_HALF_X)
    pad = column & in_z
    window = in_y & in_z & (np.abs(x) <= WINDOW_X)
    beyond = column & (z > PAD_Z[1]) & (z <= PAD_Z[1] + 0.05)
    if window.any():
        lo, hi = x[window].min(), x[window].max()
        x_offset, x_half = float(abs((lo + hi) / 2.0)), float((hi - lo) / 2.0)
    else:
        x_offset = x_half = float("nan")
    near = column & (z <= PAD_Z[1] + 0.05)
    depth = float(np.clip(PAD_Z[1] - z[near].min(), 0.0, PAD_Z[1] - PAD_Z[0])) if near.any() else 0.0
    if pad.sum() >= MIN_POINTS:
        py = y[pad]
        y_span = float(py.max() - py.min())
        # each finger first meets the target's outermost points on its side; their mean outward normal
        # (the +y finger moves along -y and meets normals pointing +y, the other finger the reverse)
        n_pad = normals[pad] / np.maximum(np.linalg.norm(normals[pad], axis=1, keepdims=True), 1e-12)
        angles = []
        for side, sign in ((py >= py.max() - CONTACT_BAND, 1.0), (py <= py.min() + CONTACT_BAND, -1.0)):
            m = n_pad[side].mean(axis=0)
            angles.append(np.degrees(np.arccos(np.clip(sign * m[1] / max(np.linalg.norm(m), 1e-12), -1.0, 1.0))))
        angle = float(max(angles))
    else:
        y_span, angle = (float(y[pad].max() - y[pad].min()) if pad.any() else 0.0), float("nan")
    if len(others):
        o = to_grasp_frame(np.asarray(others, dtype=np.float64), G)
        sweep = (np.abs(o[:, 0]) <= FINGER_HALF_X) & (np.abs(o[:, 1]) <= half_w + FINGER_THICKNESS) & \
                (o[:, 2] >= PAD_Z[0]) & (o[:, 2] <= PAD_Z[1])
        neighbours = int(sweep.sum())
    else:
        neighbours = 0
    return GraspGeometry(pad_points=int(pad.sum()), window_points=int(window.sum()), beyond_points=int(beyond.sum()),
                         x_offset=x_offset, x_half=x_half, depth=depth, y_span=y_span, contact_angle=angle,
                         neighbour_points=neighbours)


CLASSES = ("closes beside it", "too shallow", "off-centre", "non-antipodal contact", "thin between the pads",
           "neighbour in the fingers", "clutter (held alone)", "force-limited", "arm, not hand", "lift slip")
"""Drop classes, in the order :func:`classify` tests them."""


def classify(geo: GraspGeometry, replays: dict[str, str]) -> str:
    """One class per drop: first what the geometry at the grasp pose shows, then what re-executions show.

    ``replays``: outcome of the same grasp by the free hand in the same clutter (``"hand_clutter"``), on the
    target alone (``"hand_alone"``) and on the target alone with the Franka Hand's 70 N (``"hand_alone_70N"``);
    leave a replay out (or give ``"not comparable"``) where the target, alone, moved more than ``ALONE_MAX_MOVE``."""
    if geo.pad_points < MIN_POINTS:
        return "too shallow" if geo.beyond_points >= MIN_POINTS else "closes beside it"
    if geo.depth < 0.01:
        return "too shallow"
    if np.isfinite(geo.x_half) and geo.x_half > 0.01 and geo.x_offset > 0.5 * geo.x_half:
        return "off-centre"
    if np.isfinite(geo.contact_angle) and geo.contact_angle > np.degrees(np.arctan(FRICTION)):
        return "non-antipodal contact"
    if geo.y_span < 0.01:
        return "thin between the pads"
    if geo.neighbour_points >= MIN_POINTS:
        return "neighbour in the fingers"
    if replays.get("hand_clutter") == "success":
        return "arm, not hand"
    if replays.get("hand_alone") == "success":
        return "clutter (held alone)"
    if replays.get("hand_alone_70N") == "success":
        return "force-limited"
    return "lift slip"
