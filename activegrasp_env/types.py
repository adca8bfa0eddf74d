"""Public data types of the simulated world: what a robot observes, and the outcome of a grasp.

These are the only `activegrasp_env` objects that `policies/` may depend on. Nothing here imports
pybullet.

Conventions
-----------
* Units are metres, seconds and radians.
* Camera poses are **world-from-camera** 4x4 homogeneous matrices in the **OpenCV** convention:
  the camera's x axis points right in the image, y down, z forward (along the optical axis).
* A pixel (u, v) (column, row) with metric depth d unprojects to the camera-frame point
  ``d * K^-1 [u + 0.5, v + 0.5, 1]^T``, i.e. pixel centres sit at half-integer coordinates.
* Depth is the metric z-distance along the optical axis (not the ray length); pixels that see
  nothing (background beyond the far plane) hold ``inf``.
* Grasp poses: position of the grasp frame (the point midway between the fingertips) and a unit
  quaternion (x, y, z, w) of its orientation; the approach direction is its +z axis, the fingers
  close along its y axis.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a camera with square pixels and no distortion."""

    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    fx: float
    """Focal length along x, in pixels."""
    fy: float
    """Focal length along y, in pixels."""
    cx: float
    """Principal point x (pixel units, continuous coordinates: the image centre is width / 2)."""
    cy: float
    """Principal point y (pixel units, continuous coordinates: the image centre is height / 2)."""

    @staticmethod
    def from_fov(width: int, height: int, fov_y_deg: float) -> "CameraIntrinsics":
        """Intrinsics with a vertical field of view of ``fov_y_deg`` and the principal point centred."""
        if width < 1 or height < 1:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if not 1.0 <= fov_y_deg <= 170.0:
            raise ValueError(f"fov_y_deg must be in [1, 170] degrees, got {fov_y_deg}")
        f = 0.5 * height / math.tan(math.radians(fov_y_deg) / 2.0)
        return CameraIntrinsics(width, height, f, f, width / 2.0, height / 2.0)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view in degrees."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fy))


@dataclass
class RGBDView:
    """One observation of the wrist camera."""

    rgb: np.ndarray
    """(H, W, 3) uint8 colour image."""
    depth: np.ndarray
    """(H, W) float32 metric depth along the optical axis; ``inf`` where nothing was hit."""
    target_mask: np.ndarray
    """(H, W) bool, True where the target object is visible."""
    pose: np.ndarray
    """(4, 4) float64 world-from-camera transform, OpenCV convention."""
    intrinsics: CameraIntrinsics
    renderer: str = "tiny"
    """Which PyBullet renderer produced the image: ``"tiny"`` (TinyRenderer) or ``"egl"``."""

    def points_world(self, mask: np.ndarray | None = None) -> np.ndarray:
        """(M, 3) world points of the pixels with finite depth (optionally restricted to ``mask``)."""
        valid = np.isfinite(self.depth)
        if mask is not None:
            valid &= mask
        return unproject(self.depth, self.intrinsics, self.pose, valid)


def unproject(depth: np.ndarray, intrinsics: CameraIntrinsics, pose: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(M, 3) float64 world points of the pixels where ``valid`` (row-major order), by the module's convention.

    ``depth`` is (H, W) metric z-depth, ``pose`` the OpenCV world-from-camera 4x4; pixel (u, v) with depth d
    goes to ``d * K^-1 [u + 0.5, v + 0.5, 1]`` in the camera frame. The one unprojection of the project.
    """
    v, u = np.nonzero(valid)
    d = np.asarray(depth)[v, u].astype(np.float64)
    k = intrinsics
    pc = np.stack([(u + 0.5 - k.cx) / k.fx * d, (v + 0.5 - k.cy) / k.fy * d, d], axis=1)
    T = np.asarray(pose, dtype=np.float64)
    return pc @ T[:3, :3].T + T[:3, 3]


class Outcome(str, enum.Enum):
    """The paper's four grasp outcome classes."""

    SUCCESS = "success"
    """The target was lifted and is held at the end."""
    DROP = "drop"
    """The gripper touched the target but does not hold it at the end."""
    FAIL = "fail"
    """A feasible grasp was executed but the gripper never touched the target."""
    INVALID = "invalid"
    """No grasp was given, every grasp was rejected by the planner, or the executed motion deviated from
    its planned path (the physics never reached the planned grasp, so it is not labelled Fail or Drop)."""


@dataclass(frozen=True)
class Grasp:
    """A grasp of the hand's grasp frame (midway between the fingertips, approach along +z)."""

    position: np.ndarray
    """(3,) world position of the grasp frame, metres."""
    quaternion: np.ndarray
    """(4,) unit quaternion (x, y, z, w) of the grasp frame's orientation in the world."""
    width: float = 0.08
    """Opening of the gripper before closing, metres, in (0, 0.08]."""


GRASP_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw", "width")
"""Columns of a grasp row: the grasp frame's position and quaternion (x, y, z, w) in the world, and the width."""


def grasp_array(value) -> np.ndarray:
    """A grasp row or a ranked list of rows as a float64 (N, 8) array; ValueError naming the columns otherwise."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != len(GRASP_COLUMNS):
        raise ValueError(f"grasps must be an (N, 8) array with columns {GRASP_COLUMNS}, got shape {a.shape}")
    return a


@dataclass
class GraspResult:
    """What happened when the world executed a (ranked list of) grasp(s)."""

    outcome: Outcome
    executed_index: int | None = None
    """Row of the candidate list that was executed, None if none was."""
    reason: str = ""
    """Why this outcome, for every outcome (e.g. "lifted 0.150 m, held by both fingers", "the gripper never
    touched the target", "every grasp was rejected by the planner", "execution deviated from the plan: ...")."""
    rejections: list[str] = field(default_factory=list)
    """Per rejected candidate, why the planner refused it."""
    sim_time: float = 0.0
    """Simulated seconds spent executing."""
    lift_height: float = 0.0
    """How far the target rose, metres."""
    final_width: float = 0.0
    """Finger opening at the end of the hold, metres."""
