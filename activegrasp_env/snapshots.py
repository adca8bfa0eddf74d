"""In-memory snapshots of a world's simulation: PyBullet's state plus what it leaves out (motor commands,
the finger command, the world's clock), and a restore that continues bitwise as the original did.

The world is used only through :class:`~activegrasp_env.world_api.SnapshotWorld`."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from .hand_driver import MAX_WIDTH

if TYPE_CHECKING:
    from .world_api import SnapshotWorld


@dataclass
class WorldState:
    """An in-memory snapshot of the simulation (see :meth:`World.save_state`)."""

    state_id: int
    build: int
    arm_q: np.ndarray | None = None
    arm_command: tuple | None = None
    hand_target: np.ndarray | None = None
    finger_command: tuple[float, float] = (MAX_WIDTH, 40.0)
    sim_time: float = 0.0


def save_state(world: SnapshotWorld) -> WorldState:
    """Snapshot the full simulation state in memory (valid until the next scene is loaded).

    Restoring a state saved right after a scene was loaded reproduces the original continuation
    bitwise; see :meth:`restore_state` for states saved mid-contact.
    """
    sid = p.saveState(physicsClientId=world.client)
    return WorldState(
        sid,
        world.build_count,
        arm_q=None if world.arm is None else world.arm.q(),
        arm_command=None if world.arm is None else world.arm.hold_command,
        hand_target=None if world.hand is None else world.hand.drive_target.copy(),
        finger_command=world.hand_driver.finger_command,
        sim_time=world.sim_time,
    )


def restore_state(world: SnapshotWorld, state: WorldState) -> None:
    """Return to a snapshot taken by :meth:`save_state` in the current scene."""
    if state.build != world.build_count:
        raise ValueError("this state belongs to an earlier scene of the world; states are valid until the next reset")
    # PyBullet's restoreState does not drop the contact cache built since the snapshot, so the
    # continuation would warm-start from stale contacts. Separating every body and running collision
    # detection clears that cache first: a state saved at scene load then continues bitwise as the
    # original did (one saved mid-contact continues to within ~1e-6 m).
    movable = list(world.body_ids) + ([world.hand.body] if world.hand is not None else [])
    for i, b in enumerate(movable):
        p.resetBasePositionAndOrientation(b, [100.0 + 3.0 * i, 100.0, 100.0], [0, 0, 0, 1], physicsClientId=world.client)
    p.performCollisionDetection(physicsClientId=world.client)
    p.restoreState(state.state_id, physicsClientId=world.client)
    # Motor commands are not part of PyBullet's state: re-issue the ones in force at the snapshot.
    if world.arm is not None:
        world.arm.hold(*state.arm_command)
    if world.hand is not None:
        world.hand.drive(state.hand_target)
    world.hand_driver.command_fingers(*state.finger_command)
    world.sim_time = state.sim_time
