"""Small rigid-body helpers on numpy arrays (no simulator): quaternions are (x, y, z, w)."""
from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a 3x3 rotation matrix."""
    return matrices_to_quats(np.asarray(R, dtype=np.float64)[None])[0]


def matrices_to_quats(R: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w), w >= 0, of (N, 3, 3) rotation matrices."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    # 4*|component|^2 from the diagonal; the largest one is the numerically safe reference.
    mag = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22], 1)
    big = np.argmax(mag, axis=1)
    d = 2.0 * np.sqrt(np.maximum(mag[np.arange(len(R)), big], 1e-300))  # 4 * |reference component|
    wx, wy, wz = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    xy, xz, yz = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    sq = d * d / 4  # 4 * component^2
    rows = {
        0: (sq, xy, xz, wx),
        1: (xy, sq, yz, wy),
        2: (xz, yz, sq, wz),
        3: (wx, wy, wz, sq),
    }
    q = np.empty((len(R), 4))
    for b, cols in rows.items():
        i = big == b
        q[i] = np.stack([c[i] for c in cols], 1) / d[i, None]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    return q


def pose_matrix(position: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a position and a quaternion (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(quaternion)
    T[:3, 3] = position
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, quaternion) of a 4x4 homogeneous transform."""
    return np.array(T[:3, 3], dtype=np.float64), matrix_to_quat(T[:3, :3])


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """World-from-camera pose (OpenCV: z forward, y down) of a camera at ``eye`` looking at ``target``.

    The image's "up" (-y) is as close to ``up`` as possible; when the view direction is parallel to
    ``up``, the world x axis is used instead.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    z = target - eye
    n = np.linalg.norm(z)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"look_at needs distinct finite eye and target, got {eye} and {target}")
    z /= n
    up = np.asarray(up, dtype=np.float64)
    x = np.cross(z, up)  # image right = forward x up ... then y = z x x points "down"
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(x) < 1e-6:
            x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere by the spherical Fibonacci lattice."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    i = np.arange(n, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def grasp_sketch_points(row, approach_m: float = 0.06) -> np.ndarray:
    """(4, 3) world points that sketch a grasp row ``[x y z qx qy qz qw width]`` in a picture: the two fingertips
    (along the grasp frame's y axis, ``width`` apart), the centre, and a point ``approach_m`` back along the
    approach (+z), for the thumbnails, the replay and the third-person view."""
    row = np.asarray(row, dtype=np.float64)
    q = row[3:7] / (np.linalg.norm(row[3:7]) or 1.0)
    p, R, w = row[:3], quat_to_matrix(q), float(row[7])
    return np.stack([p - 0.5 * w * R[:, 1], p + 0.5 * w * R[:, 1], p, p - approach_m * R[:, 2]])
