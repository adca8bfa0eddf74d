"""Planning camera views for the arm: batched IK, collision checks (arm and camera housing), free roll.

A turn of the camera about its optical axis changes only how the image is rotated, not what it sees, so
the roll of a requested pose is free: :func:`plan_views` tries ``MotionConfig.view_roll_samples`` rolls
(0 first) and reports the pose and roll it reached. The world is used only through
:class:`~activegrasp_env.world_api.ViewPlanningWorld`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .camera import validate_pose

if TYPE_CHECKING:
    from .world_api import ViewPlanningWorld


@dataclass
class ViewPlan:
    """Reachability of candidate camera poses."""

    reachable: np.ndarray
    """(N,) bool: an IK solution exists and its configuration is collision-free."""
    q: np.ndarray
    """(N, 7) the arm configurations (meaningless where not reachable)."""
    reasons: list[str] = field(default_factory=list)
    """Per pose, '' or why it is not reachable."""
    poses: np.ndarray | None = None
    """(N, 4, 4) the camera poses the configurations reach: the requested ones turned about their optical
    axis by ``roll`` (which changes how the image is rotated, not what it sees)."""
    roll: np.ndarray | None = None
    """(N,) the roll actually used, radians (0 where the requested pose was reachable as it is)."""


def roll_order(samples: int) -> np.ndarray:
    """Rolls (radians) tried per camera pose: ``samples`` evenly spaced, 0 first, then the smallest turns."""
    rolls = 2.0 * np.pi * np.arange(samples) / samples
    rolls = np.where(rolls > np.pi + 1e-9, rolls - 2.0 * np.pi, rolls)
    return rolls[np.argsort(np.abs(rolls) + 1e-6 * (rolls < 0), kind="stable")]


def rolled(world_from_camera: np.ndarray, roll: float) -> np.ndarray:
    """The camera pose turned by ``roll`` radians about its optical (+z) axis."""
    Rz = np.eye(4)
    Rz[0, 0], Rz[0, 1], Rz[1, 0], Rz[1, 1] = np.cos(roll), -np.sin(roll), np.sin(roll), np.cos(roll)
    return world_from_camera @ Rz


def plan_views(world: ViewPlanningWorld, camera_poses: np.ndarray, free_roll: bool = True, nearest_roll: bool = False) -> ViewPlan:
    """Batched IK and final-configuration collision checks (arm and camera housing) for (N, 4, 4) camera poses.

    With ``free_roll`` the roll about each pose's optical axis is free: ``MotionConfig.view_roll_samples``
    rolls are tried (0 first), and the plan reports the pose and roll actually reachable. With
    ``nearest_roll`` every roll is solved and the collision-free one whose configuration is nearest the
    arm's current one (sum of absolute joint changes) is taken: shorter motions, for a single move.
    """
    arm = world.require_arm()
    poses = np.asarray(camera_poses, dtype=np.float64).reshape(-1, 4, 4)
    for i, T in enumerate(poses):
        validate_pose(T, f"camera pose {i}")
    n = len(poses)
    rolls = roll_order(world.config.motion.view_roll_samples if free_roll else 1)
    q, used = np.zeros((n, 7)), np.zeros(n)
    reasons = ["no IK solution within joint limits" + (f" for any of {len(rolls)} camera rolls" if len(rolls) > 1 else "")] * n
    pending = np.arange(n)
    batches = (rolls,) if nearest_roll else (rolls[:1], rolls[1:])
    for batch in batches:  # the requested roll for all first; other rolls only where needed
        if len(pending) == 0 or len(batch) == 0:
            continue
        targets = np.stack([rolled(poses[i], r) for i in pending for r in batch]) @ world.camera_from_hand
        ik = world.kin.ik(targets, arm.q(), retries=world.config.motion.view_ik_retries)
        ok = ik.ok.reshape(len(pending), len(batch))
        sols = ik.q.reshape(len(pending), len(batch), 7)
        still = []
        for row, i in enumerate(pending):
            hit = ""
            cols = np.nonzero(ok[row])[0]
            if nearest_roll:
                cols = cols[np.argsort(np.abs(sols[row, cols] - arm.q()).sum(axis=1), kind="stable")]
            for col in cols:
                hit = arm.collisions(sols[row, col], world.obstacles, self_check=True)[0]
                if not hit:
                    q[i], used[i], reasons[i] = sols[row, col], batch[col], ""
                    break
            if reasons[i]:
                if hit:
                    reasons[i] = f"final configuration in collision ({hit})"
                still.append(i)
        pending = np.array(still, dtype=int)
    reach = np.array([r == "" for r in reasons], dtype=bool)
    out = np.stack([rolled(T, r) for T, r in zip(poses, used)]) if n else poses.copy()
    return ViewPlan(reachable=reach, q=q, reasons=reasons, poses=out, roll=used)
