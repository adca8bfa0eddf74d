"""The env's observation layout, and conversion back to :class:`RGBDView` objects for policies.

The observation is a flat ``Dict`` (the README's table; V view slots = initial views + view budget, K candidates):

=====================  ==================================  ==========================================================
key                    space                               content
=====================  ==================================  ==========================================================
``rgb``                Box uint8 (V, H, W, 3)              colour of each view slot
``depth``              Box float32 (V, H, W), metres       z-depth, 0 = no return
``mask``               Box uint8 (V, H, W)                 1 where the target is seen
``view_valid``         MultiBinary(V)                      which slots hold a view
``camera_poses``       Box float64 (V, 4, 4)               world-from-camera (OpenCV) where the camera was; zeros
                                                           in an empty slot
``intrinsics``         Box float64 (3, 3)                  pinhole K
``candidate_centre``   Box float64 (3,), the workspace     the point every candidate view looks at: the env's
                       box (:func:`workspace_bounds`)      target-centroid estimate from the initial views (clipped
                                                           to the workspace box), or the clutter region's centre
                                                           when the target is not seen (``info["centroid_estimate"]``)
``candidate_poses``    Box float64 (K, 4, 4)               candidate camera poses, each looking at
                                                           ``candidate_centre`` from 0.3-0.5 m away
                                                           (``ProtocolConfig.radius_range``)
``candidate_mask``     MultiBinary(K)                      reachable and not yet visited
``views_taken``        Discrete(V + 1)                     views in the slots
``views_left``         Discrete(budget + 1)                views left in the budget
=====================  ==================================  ==========================================================
"""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from .config import GraspConfig, TableConfig
from .types import CameraIntrinsics, RGBDView


ARM_REACH = 1.5
"""Bound (m) on each coordinate of a camera position the arm can hold. The Panda's base sits at the world
origin; the lengths of its joint offsets (``panda.urdf``: 0.333, 0.316, 0.0825, |(-0.0825, 0.384)| = 0.393,
0.088 and 0.107 m) plus the camera's mount on the hand (0.074 m) add up to 1.393 m."""
MIN_FOV_DEG = 1.0
"""Smallest vertical field of view ``CameraIntrinsics.from_fov`` accepts; bounds the focal length."""


def workspace_bounds(table: TableConfig | None = None, grasp: GraspConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the workspace box: the table's x/y extent and the grasp height range."""
    table = table or TableConfig()
    grasp = grasp or GraspConfig()
    low = np.array([table.x_range[0], table.y_range[0], grasp.workspace_z[0]], dtype=np.float64)
    high = np.array([table.x_range[1], table.y_range[1], grasp.workspace_z[1]], dtype=np.float64)
    return low, high


def pose_box(n: int, xyz_low, xyz_high) -> spaces.Box:
    """Box of ``n`` homogeneous 4x4 poses: rotation entries in [-1, 1], translation in [xyz_low, xyz_high],
    bottom-row entries in [0, 1] (they are (0, 0, 0, 1); an all-zero matrix marks an empty view slot).

    Gymnasium's checker warns about a Box entry whose low equals its high, so constant entries get [0, 1].
    """
    low = np.zeros((4, 4))
    high = np.ones((4, 4))
    low[:3, :3] = -1.0
    low[:3, 3], high[:3, 3] = xyz_low, xyz_high
    return spaces.Box(np.broadcast_to(low, (n, 4, 4)).copy(), np.broadcast_to(high, (n, 4, 4)).copy(), dtype=np.float64)


def intrinsics_box(width: int, height: int) -> spaces.Box:
    """Box of a pinhole K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] for a ``width`` x ``height`` image.

    fx, fy in [0, f_max] with f_max the focal length of the narrowest field of view the camera accepts
    (``MIN_FOV_DEG``) on the longer side; cx in [0, width], cy in [0, height]; the constant entries
    (0 and 1) in [0, 1].
    """
    f_max = 0.5 * max(width, height) / math.tan(math.radians(MIN_FOV_DEG) / 2.0)
    low = np.zeros((3, 3))
    high = np.ones((3, 3))
    high[0, 0] = high[1, 1] = f_max
    high[0, 2], high[1, 2] = float(width), float(height)
    return spaces.Box(low, high, dtype=np.float64)


def observation_space(
    num_slots: int,
    height: int,
    width: int,
    num_candidates: int,
    view_budget: int,
    far: float,
    *,
    workspace: tuple[np.ndarray, np.ndarray] | None = None,
    candidate_radius: float = 0.5,
) -> spaces.Dict:
    """The flat Dict observation space of the ActiveGrasp envs (fixed shapes, finite bounds; docs/env.md has the table).

    ``camera_poses`` hold where the camera actually was (anywhere the arm reaches: each coordinate within
    ``ARM_REACH`` of the base); ``candidate_centre`` is the target-centroid estimate, which the env clips to
    ``workspace`` (default :func:`workspace_bounds`), and ``candidate_poses`` lie within ``candidate_radius`` of it.
    """
    v, k = num_slots, num_candidates
    lo, hi = workspace if workspace is not None else workspace_bounds()
    return spaces.Dict(
        {
            "rgb": spaces.Box(0, 255, (v, height, width, 3), np.uint8),
            "depth": spaces.Box(0.0, far, (v, height, width), np.float32),
            "mask": spaces.Box(0, 1, (v, height, width), np.uint8),
            "view_valid": spaces.MultiBinary(v),
            "camera_poses": pose_box(v, [-ARM_REACH] * 3, [ARM_REACH] * 3),
            "intrinsics": intrinsics_box(width, height),
            "candidate_centre": spaces.Box(np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64), dtype=np.float64),
            "candidate_poses": pose_box(k, np.asarray(lo) - candidate_radius, np.asarray(hi) + candidate_radius),
            "candidate_mask": spaces.MultiBinary(k),
            "views_taken": spaces.Discrete(v + 1),
            "views_left": spaces.Discrete(view_budget + 1),
        }
    )


def views_from_observation(obs: dict) -> list[RGBDView]:
    """The views an observation holds, as RGBDView objects (depth 0 -> inf, mask -> bool)."""
    K = np.asarray(obs["intrinsics"], dtype=np.float64)
    h, w = obs["depth"].shape[1:3]
    k = CameraIntrinsics(int(w), int(h), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    out = []
    for i in np.nonzero(np.asarray(obs["view_valid"]))[0]:
        d = np.asarray(obs["depth"][i], dtype=np.float32).copy()
        d[d <= 0] = np.inf
        out.append(
            RGBDView(
                rgb=np.asarray(obs["rgb"][i]),
                depth=d,
                target_mask=np.asarray(obs["mask"][i]).astype(bool),
                pose=np.asarray(obs["camera_poses"][i], dtype=np.float64),
                intrinsics=k,
            )
        )
    return out
