"""A free-floating Panda hand moved by a fixed constraint (VGN-style), for fast grasp labelling."""
from __future__ import annotations

from typing import Callable

import numpy as np
import pybullet as p

from .geometry import matrix_to_pose
from .hand_driver import MAX_WIDTH, HandDriver, link_index


class FreeHand(HandDriver):
    """The Panda hand alone; its pose is driven by a fixed constraint to the world."""

    PARK = np.array([0.0, 0.0, 2.0])

    def __init__(self, client: int, dt: float, urdf: str, max_force: float = 300.0):
        self.client = client
        self.dt = dt
        self.max_force = max_force
        self.body = p.loadURDF(urdf, basePosition=self.PARK.tolist(), physicsClientId=client)
        self.hand_link = -1
        self.finger_joints = (link_index(client, self.body, "panda_leftfinger"), link_index(client, self.body, "panda_rightfinger"))
        self.camera_link = link_index(client, self.body, "wrist_camera")
        for j in self.finger_joints:
            p.changeDynamics(self.body, j, lateralFriction=1.0, spinningFriction=0.002, physicsClientId=client)
        self.constraint = p.createConstraint(
            self.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], self.PARK.tolist(), physicsClientId=client
        )
        self.reset_fingers(MAX_WIDTH)
        self.park()

    @property
    def contact_links(self) -> tuple[int, ...]:
        """Links whose contact with the target counts as 'the gripper touched it'."""
        return (-1, *self.finger_joints)

    def teleport(self, T: np.ndarray) -> None:
        """Place the hand at a world-from-hand pose instantly and hold it there."""
        pos, q = matrix_to_pose(T)
        p.resetBasePositionAndOrientation(self.body, pos.tolist(), q.tolist(), physicsClientId=self.client)
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self.drive(T)

    def park(self) -> None:
        """Move the hand out of the way (2 m above the table)."""
        T = np.eye(4)
        T[:3, 3] = self.PARK
        self.teleport(T)

    def drive(self, T: np.ndarray, q: np.ndarray | None = None) -> None:
        """Hold the hand at ``T``; ``q``, if given, is ``T``'s rotation as a quaternion (saves converting it)."""
        pos, q = (T[:3, 3], q) if q is not None else matrix_to_pose(T)
        self.drive_target = np.array(T, dtype=np.float64)
        p.changeConstraint(self.constraint, pos.tolist(), q.tolist(), maxForce=self.max_force, physicsClientId=self.client)

    def move_hand_linear(self, goal: np.ndarray, speed: float, step: Callable[[], None]) -> bool:
        """Move the hand in a straight line to a world-from-hand pose at ``speed`` m/s."""
        start = self.hand_pose()
        dist = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
        n = max(1, int(np.ceil(dist / speed / self.dt)))
        T = goal.copy()
        q = matrix_to_pose(T)[1]  # the orientation is the goal's all along
        for i in range(1, n + 1):
            T[:3, 3] = start[:3, 3] + (goal[:3, 3] - start[:3, 3]) * (i / n)
            self.drive(T, q)
            step()
        for _ in range(12):
            step()
        return True
