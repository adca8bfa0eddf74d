"""What the arm and the free-floating hand share: both drive a Panda hand (fingers, frames, contacts).

:class:`HandDriver` is the interface: :class:`~activegrasp_env.arm.PandaArm` moves the hand through its joints,
:class:`~activegrasp_env.free_hand.FreeHand` through a constraint to the world.
"""
from __future__ import annotations

import abc
from typing import Callable

import numpy as np
import pybullet as p

from .geometry import pose_matrix

HAND_FROM_GRASP = np.eye(4)
HAND_FROM_GRASP[2, 3] = 0.105
"""The grasp frame (midway between the fingertip pads, ``panda_grasptarget`` of the URDF) in the hand frame."""
MAX_WIDTH = 0.08
"""Maximum opening of the Panda hand, metres."""


def link_index(client: int, body: int, link_name: str) -> int:
    """Index of the link called ``link_name`` in a multibody (-1 for its base); KeyError listing the links if absent."""
    names = {p.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        names[p.getJointInfo(body, j, physicsClientId=client)[12].decode()] = j
    if link_name not in names:
        raise KeyError(f"body {body} has no link {link_name!r}; links: {sorted(names)}")
    return names[link_name]


def link_name(client: int, body: int, link: int) -> str:
    """Name of link ``link`` of a multibody (its base for -1)."""
    if link < 0:
        return p.getBodyInfo(body, physicsClientId=client)[0].decode()
    return p.getJointInfo(body, link, physicsClientId=client)[12].decode()


class HandDriver(abc.ABC):
    """Something that drives the Panda hand in the simulation: the arm, or the free-floating hand's constraint."""

    client: int
    body: int
    finger_command: tuple[float, float] = (MAX_WIDTH, 40.0)
    """Last commanded (opening, force) of the fingers."""
    hand_link: int
    finger_joints: tuple[int, int]
    camera_link: int
    """Link index of the wrist camera's housing (see :mod:`activegrasp_env.urdf`)."""

    @property
    def contact_links(self) -> tuple[int, ...]:
        """Links whose contact with the target counts as 'the gripper touched it'."""
        return (self.hand_link, *self.finger_joints)

    def hand_pose(self) -> np.ndarray:
        """World-from-hand 4x4 pose (``panda_hand`` link frame)."""
        if self.hand_link < 0:
            pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        else:
            st = p.getLinkState(self.body, self.hand_link, computeForwardKinematics=True, physicsClientId=self.client)
            pos, orn = st[4], st[5]
        return pose_matrix(np.array(pos), np.array(orn))

    def finger_positions(self) -> np.ndarray:
        """(2,) positions of the two finger joints, metres each (opening = their sum)."""
        return np.array([p.getJointState(self.body, j, physicsClientId=self.client)[0] for j in self.finger_joints])

    def width(self) -> float:
        """Current opening between the fingers, metres."""
        return float(self.finger_positions().sum())

    def reset_fingers(self, width: float) -> None:
        """Teleport the fingers to an opening (no simulation), and hold it."""
        half = float(np.clip(width, 0.0, MAX_WIDTH)) / 2.0
        for j in self.finger_joints:
            p.resetJointState(self.body, j, half, 0.0, physicsClientId=self.client)
        self.command_fingers(width, force=40.0)

    def command_fingers(self, width: float, force: float) -> None:
        """Position-control the fingers towards an opening with a bounded force per finger."""
        half = float(np.clip(width, 0.0, MAX_WIDTH)) / 2.0
        self.finger_command = (float(width), float(force))
        p.setJointMotorControlArray(
            self.body,
            list(self.finger_joints),
            p.POSITION_CONTROL,
            targetPositions=[half, half],
            forces=[force, force],
            positionGains=[0.05, 0.05],
            velocityGains=[1.0, 1.0],
            physicsClientId=self.client,
        )

    @abc.abstractmethod
    def move_hand_linear(self, goal: np.ndarray, speed: float, step: Callable[[], None]) -> bool:
        """Move the hand in a straight line to a world-from-hand pose, calling ``step`` every sim step."""
