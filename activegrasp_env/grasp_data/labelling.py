"""Labelling grasp candidates with the free-floating hand, from a scene's saved state.

Two executors share the world's planning and classification code (:mod:`activegrasp_env.grasp_execution`):

* ``full``: :meth:`World.execute_grasps`, the benchmark's own sequence (pre-grasp, 10 cm approach, close,
  15 cm lift, 1 s hold) with every scene object free to move.
* ``fast`` (the default for data generation): the same plan check (the approach and lift sweeps must be
  collision-free), then the hand is placed at the grasp pose directly (the approach was just checked to
  touch nothing), the objects other than the target are held static (they still block the fingers and
  support the target, but the solver no longer works on the whole pile), and the hold is shortened.
  :func:`agreement` measures how often it gives the full sequence's label; docs/grasp_data.md reports it.

Every label comes with a reason class (:data:`REASONS`). The world is used only through
:class:`~activegrasp_env.world_api.LabellingWorld`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from ..grasp_execution import ContactWatch, GraspPlan, as_grasps, close_lift_classify, plan_grasp, validate_grasp
from ..types import Outcome

if TYPE_CHECKING:
    from ..world_api import LabellingWorld

REASONS = ("success", "collision", "never_touched", "slipped", "too_wide", "deviated", "invalid_row")
"""Why a candidate got its label: it was lifted and held; the hand collides at the grasp pose or along the
approach or lift (the benchmark's planner would reject it: Invalid); it never touched the target (Fail);
it touched but did not hold it (Drop); the fingers were pushed past their 8 cm (never a grasp); the motion
deviated from its plan (Invalid); the row is malformed or off the table (Invalid)."""
OUTCOMES = tuple(o.name.lower() for o in Outcome)


@dataclass(frozen=True)
class LabelConfig:
    """How candidates are executed for their labels."""

    mode: str = "fast"
    """``"fast"`` (see the module docstring) or ``"full"`` (the benchmark's exact sequence)."""
    hold_time: float = 0.3
    """Fast mode: seconds the target must stay held after the lift (the full sequence holds 1 s)."""
    static_others: bool = True
    """Fast mode: hold every object but the target static while labelling."""

    def __post_init__(self) -> None:
        if self.mode not in ("fast", "full"):
            raise ValueError(f"mode must be 'fast' or 'full', got {self.mode!r}")
        if self.hold_time < 0:
            raise ValueError(f"hold_time must be >= 0, got {self.hold_time}")


@dataclass
class Label:
    """The label of one candidate."""

    outcome: Outcome
    reason: str
    """One of :data:`REASONS`."""
    lift_height: float = 0.0
    final_width: float = 0.0

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS


def _reason(outcome: Outcome, details: dict, max_width: float) -> str:
    if outcome is Outcome.SUCCESS:
        return "success"
    if outcome is Outcome.INVALID:
        return "deviated"
    if details.get("final_width", 0.0) > max_width:
        return "too_wide"
    return "slipped" if details.get("touched") else "never_touched"


class Labeller:
    """Labels candidates in the world's current scene, each from the same saved state.

    ``world`` must have ``gripper="free_hand"`` and a loaded scene; construction prepares the scene for the
    chosen mode (fast: other objects made static) and saves the state every label starts from.
    """

    def __init__(self, world: LabellingWorld, config: LabelConfig = LabelConfig()):
        if world.hand is None:
            raise ValueError("labelling needs a world with gripper='free_hand'")
        if world.scene is None:
            raise RuntimeError("load a scene before labelling")
        self.world, self.config = world, config
        if config.mode == "fast" and config.static_others:
            for b in world.body_ids:
                if b != world.target_id:
                    p.changeDynamics(b, -1, mass=0.0, physicsClientId=world.client)
        self.state = world.save_state()
        self._grasp_cfg = replace(world.config.grasp, hold_time=config.hold_time)

    def label(self, row: np.ndarray) -> Label:
        """The label of one grasp row ``[x y z qx qy qz qw width]``."""
        w = self.world
        w.restore_state(self.state)
        rows = np.asarray(row, dtype=np.float64)[None]
        g = as_grasps(rows)[0]
        why = validate_grasp(g, w.config.table, w.config.grasp)
        if why:
            return Label(Outcome.INVALID, "invalid_row")
        if self.config.mode == "full":
            r = w.execute_grasp_rows(rows)  # its form was checked just above
            if r.executed_index is None:
                return Label(Outcome.INVALID, "collision")
            details = {"final_width": r.final_width, "touched": r.outcome is not Outcome.FAIL}
            return Label(r.outcome, _reason(r.outcome, details, w.config.grasp.max_width), r.lift_height, r.final_width)
        plan = plan_grasp(w, g)
        if not isinstance(plan, GraspPlan):
            return Label(Outcome.INVALID, "collision")
        return self._execute_fast(plan)

    def _execute_fast(self, plan: GraspPlan) -> Label:
        w, hand, cfg = self.world, self.world.hand, self._grasp_cfg
        hand.teleport(plan.grasp)
        hand.reset_fingers(plan.width)
        watch = ContactWatch(w.client, hand, w.target_id)
        z0 = p.getBasePositionAndOrientation(w.target_id, physicsClientId=w.client)[0][2]

        def step() -> None:
            w.step()
            watch.check()

        outcome, details = close_lift_classify(w.client, hand, w.target_id, plan.lift, cfg, step, w.config.time_step, watch, z0)
        return Label(outcome, _reason(outcome, details, cfg.max_width), details["lift_height"], details["final_width"])

    def label_all(self, rows: np.ndarray) -> list[Label]:
        """Labels of (N, 8) rows, in order."""
        return [self.label(r) for r in np.asarray(rows, dtype=np.float64).reshape(-1, 8)]


def agreement(a: list[Label], b: list[Label]) -> dict:
    """How often two label lists agree: on success vs not, and on the reason class."""
    if len(a) != len(b):
        raise ValueError(f"label lists differ in length: {len(a)} vs {len(b)}")
    n = len(a)
    same = sum(x.success == y.success for x, y in zip(a, b))
    reason = sum(x.reason == y.reason for x, y in zip(a, b))
    return {"n": n, "success_agreement": same / n if n else float("nan"),
            "reason_agreement": reason / n if n else float("nan"),
            "success_a": sum(x.success for x in a), "success_b": sum(y.success for y in b)}


__all__ = ["LabelConfig", "Label", "Labeller", "REASONS", "OUTCOMES", "agreement"]
