"""Grasp execution and the paper's outcome classes, shared by the arm and the free-floating hand.

The sequence: validate each candidate row; plan (pre-grasp backed off along the approach axis, the grasp
pose, collision checks with the fingers open); execute the first accepted one: move to the pre-grasp,
open, approach in a straight line, close with a bounded force, lift, hold; classify.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import pybullet as p

from .config import GraspConfig, TableConfig
from .geometry import invert, pose_matrix
from .gripper import HAND_FROM_GRASP, MAX_WIDTH, Gripper
from .types import Grasp, GraspResult, Outcome

GRASP_FROM_HAND = invert(HAND_FROM_GRASP)


def as_grasps(grasps: Grasp | Sequence[Grasp] | np.ndarray | None) -> list[Grasp]:
    """Normalise a grasp, a list of grasps or an (N, 8) array [x y z qx qy qz qw width] into a list."""
    if grasps is None:
        return []
    if isinstance(grasps, Grasp):
        return [grasps]
    if isinstance(grasps, np.ndarray):
        a = np.asarray(grasps, dtype=np.float64)
        if a.ndim == 1:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != 8:
            raise ValueError(f"a grasp array must have shape (N, 8) = [x, y, z, qx, qy, qz, qw, width], got {a.shape}")
        return [Grasp(r[:3].copy(), r[3:7].copy(), float(r[7])) for r in a]
    return list(grasps)


def is_padding(g: Grasp) -> bool:
    """True for an all-NaN row (the padding of a fixed-size grasp list)."""
    return bool(np.all(np.isnan(np.concatenate([np.asarray(g.position, float), np.asarray(g.quaternion, float), [g.width]]))))


def validate_grasp(g: Grasp, table: TableConfig, cfg: GraspConfig) -> str:
    """'' if the grasp row is well-formed and on the table, else why it is rejected."""
    pos = np.asarray(g.position, dtype=np.float64)
    q = np.asarray(g.quaternion, dtype=np.float64)
    if pos.shape != (3,) or q.shape != (4,):
        return f"position must have 3 values and quaternion 4, got {pos.shape} and {q.shape}"
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q)) and np.isfinite(g.width)):
        return "NaN or inf in the grasp pose or width"
    if np.linalg.norm(q) < 1e-6:
        return "zero-norm quaternion"
    if not 0.0 < g.width <= MAX_WIDTH + 1e-9:
        return f"width {g.width:.4f} m outside (0, {MAX_WIDTH}]"
    (x0, x1), (y0, y1), (z0, z1) = table.x_range, table.y_range, cfg.workspace_z
    if not (x0 <= pos[0] <= x1 and y0 <= pos[1] <= y1 and z0 <= pos[2] <= z1):
        return f"grasp position {np.round(pos, 3).tolist()} is off the table workspace x{table.x_range} y{table.y_range} z{cfg.workspace_z}"
    return ""


def grasp_hand_poses(g: Grasp, cfg: GraspConfig) -> tuple[np.ndarray, np.ndarray]:
    """World-from-hand poses (pre-grasp, grasp) of a validated grasp."""
    q = np.asarray(g.quaternion, dtype=np.float64)
    T_grasp = pose_matrix(np.asarray(g.position, dtype=np.float64), q / np.linalg.norm(q))
    hand = T_grasp @ GRASP_FROM_HAND
    pre = hand.copy()
    pre[:3, 3] -= cfg.pregrasp_distance * hand[:3, 2]
    return pre, hand


class ContactWatch:
    """Records whether the gripper ever touched the target while stepping."""

    def __init__(self, client: int, gripper: Gripper, target: int):
        self.client, self.gripper, self.target = client, gripper, target
        self.links = set(gripper.contact_links)
        self.touched = False

    def check(self) -> None:
        """Look at the current contacts once."""
        if self.touched:
            return
        for c in p.getContactPoints(self.gripper.body, self.target, physicsClientId=self.client):
            if c[3] in self.links:
                self.touched = True
                return

    def fingers_in_contact(self) -> bool:
        """True when both fingers touch the target now."""
        links = {c[3] for c in p.getContactPoints(self.gripper.body, self.target, physicsClientId=self.client)}
        return all(j in links for j in self.gripper.finger_joints)


def close_lift_classify(
    client: int,
    gripper: Gripper,
    target: int,
    hand_goal: np.ndarray,
    width: float,
    cfg: GraspConfig,
    step: Callable[[], None],
    dt: float,
) -> tuple[Outcome, dict]:
    """From the pre-grasp: open, approach to ``hand_goal``, close, lift, hold; return the outcome and details."""
    watch = ContactWatch(client, gripper, target)

    def stepw() -> None:
        step()
        watch.check()

    z0 = p.getBasePositionAndOrientation(target, physicsClientId=client)[0][2]
    gripper.command_fingers(width, cfg.close_force)
    for _ in range(int(0.15 / dt)):
        stepw()
    details: dict = {}
    if not gripper.move_hand_linear(hand_goal, cfg.approach_speed, stepw):
        details["note"] = "approach path could not be followed"
    gripper.command_fingers(0.0, cfg.close_force)
    for _ in range(int(cfg.close_time / dt)):
        stepw()
    lift = gripper.hand_pose()
    lift[2, 3] += cfg.lift_height
    if not gripper.move_hand_linear(lift, cfg.approach_speed, stepw):
        details["note"] = "lift path could not be followed"
    for _ in range(int(cfg.hold_time / dt)):
        stepw()
    rise = p.getBasePositionAndOrientation(target, physicsClientId=client)[0][2] - z0
    w = gripper.width()
    held = watch.fingers_in_contact() and rise >= cfg.success_lift and cfg.min_width < w <= cfg.max_width
    details.update(lift_height=float(rise), final_width=float(w), touched=watch.touched)
    if w > cfg.max_width:
        details["note"] = f"fingers pushed past the {MAX_WIDTH} m limit (opening {w:.4f} m): not a grasp"
    if held:
        return Outcome.SUCCESS, details
    return (Outcome.DROP if watch.touched else Outcome.FAIL), details


def make_result(outcome: Outcome, index: int | None, details: dict, rejections: list[str], sim_time: float, reason: str = "") -> GraspResult:
    """Assemble a GraspResult."""
    return GraspResult(
        outcome=outcome,
        executed_index=index,
        reason=reason or details.get("note", ""),
        rejections=rejections,
        sim_time=sim_time,
        lift_height=details.get("lift_height", 0.0),
        final_width=details.get("final_width", 0.0),
    )
