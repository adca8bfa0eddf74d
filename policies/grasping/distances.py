"""Distances between grasps that respect the parallel gripper's symmetry."""
from __future__ import annotations

import numpy as np


def grasp_distances(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(translation (m), rotation (rad)) distance matrices between grasp rows a (n, 8) and b (m, 8), each
    grasp compared with the other's nearer of its two symmetric versions (turned 180 deg about the approach)."""
    from scipy.spatial.transform import Rotation

    t = np.linalg.norm(a[:, None, :3] - b[None, :, :3], axis=-1)
    Ra = Rotation.from_quat(a[:, 3:7]).as_matrix()
    Rb = Rotation.from_quat(b[:, 3:7]).as_matrix()
    flip = np.diag([-1.0, -1.0, 1.0])
    ang = []
    for Rb_ in (Rb, Rb @ flip):
        tr = np.einsum("nij,mij->nm", Ra, Rb_)
        ang.append(np.arccos(np.clip((tr - 1) / 2, -1.0, 1.0)))
    return t, np.minimum(*ang)
