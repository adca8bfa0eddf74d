"""What the world's helper modules may use of a :class:`~activegrasp_env.world.World`: one Protocol per helper.

Each helper module takes its world typed with the Protocol below that lists exactly the members it uses:

=============================  ==================================================================
Protocol                       used by
=============================  ==================================================================
:class:`ViewPlanningWorld`     :mod:`.view_planning` (batched IK and collision checks of camera poses)
:class:`GraspingWorld`         :mod:`.grasp_execution` (planning and executing a grasp)
:class:`SnapshotWorld`         :mod:`.snapshots` (saving and restoring the simulation)
:class:`SceneBuildingWorld`    :mod:`.scene_generation` (dropping, settling and recording objects)
:class:`LabellingWorld`        :mod:`.grasp_data.labelling` (labelling grasp candidates)
:class:`RecordingWorld`        :mod:`.grasp_data.scene_record` (one labelled scene of a dataset)
=============================  ==================================================================

:class:`~activegrasp_env.world.World` implements every one of them with public members (structurally: it does
not inherit from them). This module imports no simulator code at run time, so a helper imports it (under
``TYPE_CHECKING``) without importing ``world.py``, which imports the helpers.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, Sequence

import numpy as np

if TYPE_CHECKING:
    from .arm import PandaArm
    from .config import WorldConfig
    from .free_hand import FreeHand
    from .hand_driver import HandDriver
    from .kinematics import PandaKinematics
    from .objects import ObjectSet, ObjectSpec
    from .scene import Scene
    from .snapshots import WorldState
    from .types import GraspResult, RGBDView


class ViewPlanningWorld(Protocol):
    """What :func:`~activegrasp_env.view_planning.plan_views` uses."""

    config: WorldConfig
    kin: PandaKinematics
    camera_from_hand: np.ndarray

    @property
    def obstacles(self) -> list[int]: ...

    def require_arm(self) -> PandaArm: ...


class GraspingWorld(Protocol):
    """What :mod:`~activegrasp_env.grasp_execution` uses to plan and execute a grasp."""

    config: WorldConfig
    client: int
    arm: PandaArm | None
    hand: FreeHand | None
    hand_driver: HandDriver
    kin: PandaKinematics
    body_ids: list[int]
    body_labels: dict[int, str]

    @property
    def obstacles(self) -> list[int]: ...

    @property
    def target_id(self) -> int: ...

    def plan_transit(self, q_goal: np.ndarray) -> tuple[np.ndarray | None, str]: ...

    def step(self, n: int = 1) -> None: ...


class SnapshotWorld(Protocol):
    """What :mod:`~activegrasp_env.snapshots` saves and restores."""

    client: int
    arm: PandaArm | None
    hand: FreeHand | None
    hand_driver: HandDriver
    body_ids: list[int]
    sim_time: float

    @property
    def build_count(self) -> int: ...


class SceneBuildingWorld(Protocol):
    """What :mod:`~activegrasp_env.scene_generation` builds scenes with."""

    config: WorldConfig
    client: int
    objects: ObjectSet
    sim_time: float

    def build(self) -> None: ...

    def load_body(self, spec: ObjectSpec, position: Sequence[float], orientation: Sequence[float]) -> int: ...


class LabellingWorld(GraspingWorld, Protocol):
    """What :class:`~activegrasp_env.grasp_data.labelling.Labeller` uses (it plans grasps: a :class:`GraspingWorld`)."""

    scene: Scene | None

    def save_state(self) -> WorldState: ...

    def restore_state(self, state: WorldState) -> None: ...

    def execute_grasp_rows(self, rows: np.ndarray) -> GraspResult: ...


class RecordingWorld(LabellingWorld, Protocol):
    """What :func:`~activegrasp_env.grasp_data.scene_record.make_scene_record` uses (it labels: a
    :class:`LabellingWorld`)."""

    def generate_scene(self, seed: int | np.random.Generator) -> Scene: ...

    def object_spec(self, name: str, scale: float) -> ObjectSpec: ...

    def render(self, world_from_camera: np.ndarray) -> RGBDView: ...
