"""Grasp planning, execution and the paper's outcome classes, shared by the arm and the free-floating hand.

The sequence, top to bottom:

1. **Check** each candidate row: its form (3 + 4 finite numbers and a finite width) where no public entry
   checked it yet (:func:`grasp_form_error`), then what the planner refuses outright (zero-norm
   quaternion, width, off the table: :func:`precheck_grasp`).
2. **Plan the whole motion before anything moves** (:func:`plan_grasp`): the grasp configuration (several
   distinct IK solutions are tried, closest first), the straight approach from the pre-grasp (backed off
   along the approach axis), the straight lift, and for the arm the joint-space transit to the pre-grasp;
   every path inside the joint limits (with a margin), without IK branch jumps, and collision-free
   (robot and camera housing, fingers open; the lift ignores the target, which moves with the hand).
   A row whose plan is infeasible is rejected with a reason and the next row is tried.
3. **Execute** the accepted plan (:func:`execute_plan`): transit, open, approach, close with a bounded
   force, lift, hold.
4. **Classify**: Success (risen >= ``success_lift`` and held by both fingers), Drop (touched, not held),
   Fail (never touched). If the executed motion deviated from its plan (the hand ended the approach or the
   lift away from the planned pose), the physics never judged the planned grasp: the trial is Invalid
   with the reason, never Fail or Drop.

The world is used only through :class:`~activegrasp_env.world_api.GraspingWorld`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np
import pybullet as p

from .config import GraspConfig, TableConfig
from .geometry import invert, matrix_to_quat, pose_matrix
from .hand_driver import HAND_FROM_GRASP, MAX_WIDTH, HandDriver
from .types import Grasp, GraspResult, Outcome, grasp_array

if TYPE_CHECKING:
    from .world_api import GraspingWorld

GRASP_FROM_HAND = invert(HAND_FROM_GRASP)


def as_grasps(grasps: Grasp | Sequence[Grasp] | np.ndarray | None) -> list[Grasp]:
    """Normalise a grasp, a list of grasps or an (N, 8) array [x y z qx qy qz qw width] into a list.

    An array's shape is checked here (:func:`~activegrasp_env.types.grasp_array`); its rows are not."""
    if grasps is None:
        return []
    if isinstance(grasps, Grasp):
        return [grasps]
    if isinstance(grasps, np.ndarray):
        return rows_as_grasps(grasp_array(grasps))
    return list(grasps)


def rows_as_grasps(rows: np.ndarray) -> list[Grasp]:
    """Grasps of an (N, 8) float64 array whose shape was checked already (nothing is checked here)."""
    return [Grasp(r[:3].copy(), r[3:7].copy(), float(r[7])) for r in rows]


def is_padding(g: Grasp) -> bool:
    """True for an all-NaN row (the padding of a fixed-size grasp list)."""
    return bool(np.all(np.isnan(np.concatenate([np.asarray(g.position, float), np.asarray(g.quaternion, float), [g.width]]))))


def grasp_form_error(g: Grasp) -> str:
    """'' if the grasp has a 3-vector position, a 4-vector quaternion and a width, all finite, else why not.

    Rows the env's action parser (:func:`activegrasp_env.actions.grasp_rows`) accepted always pass: their
    form is not checked again (:meth:`World.execute_grasp_rows <activegrasp_env.world.World.execute_grasp_rows>`)."""
    pos = np.asarray(g.position, dtype=np.float64)
    q = np.asarray(g.quaternion, dtype=np.float64)
    if pos.shape != (3,) or q.shape != (4,):
        return f"position must have 3 values and quaternion 4, got {pos.shape} and {q.shape}"
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q)) and np.isfinite(g.width)):
        return "NaN or inf in the grasp pose or width"
    return ""


def precheck_grasp(g: Grasp, table: TableConfig, cfg: GraspConfig) -> str:
    """'' unless the planner refuses a well-formed grasp outright (zero-norm quaternion, width outside
    (0, ``MAX_WIDTH``], position off the table workspace); then why."""
    pos = np.asarray(g.position, dtype=np.float64)
    q = np.asarray(g.quaternion, dtype=np.float64)
    if np.linalg.norm(q) < 1e-6:
        return "zero-norm quaternion"
    if not 0.0 < g.width <= MAX_WIDTH + 1e-9:
        return f"width {g.width:.4f} m outside (0, {MAX_WIDTH}]"
    (x0, x1), (y0, y1), (z0, z1) = table.x_range, table.y_range, cfg.workspace_z
    if not (x0 <= pos[0] <= x1 and y0 <= pos[1] <= y1 and z0 <= pos[2] <= z1):
        return f"grasp position {np.round(pos, 3).tolist()} is off the table workspace x{table.x_range} y{table.y_range} z{cfg.workspace_z}"
    return ""


def validate_grasp(g: Grasp, table: TableConfig, cfg: GraspConfig) -> str:
    """'' if the grasp row is well-formed (:func:`grasp_form_error`) and not refused outright
    (:func:`precheck_grasp`), else why it is rejected."""
    return grasp_form_error(g) or precheck_grasp(g, table, cfg)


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

    def __init__(self, client: int, gripper: HandDriver, target: int):
        self.client, self.hand_driver, self.target = client, gripper, target
        self.links = set(gripper.contact_links)
        self.touched = False

    def check(self) -> None:
        """Look at the current contacts once."""
        if self.touched:
            return
        for c in p.getContactPoints(self.hand_driver.body, self.target, physicsClientId=self.client):
            if c[3] in self.links:
                self.touched = True
                return

    def fingers_in_contact(self) -> bool:
        """True when both fingers touch the target now."""
        links = {c[3] for c in p.getContactPoints(self.hand_driver.body, self.target, physicsClientId=self.client)}
        return all(j in links for j in self.hand_driver.finger_joints)


@dataclass
class GraspPlan:
    """A grasp whose whole motion was planned (and found feasible) before anything moved."""

    pre: np.ndarray
    """World-from-hand pose at the pre-grasp."""
    grasp: np.ndarray
    """World-from-hand pose at the grasp."""
    lift: np.ndarray
    """World-from-hand pose at the top of the lift."""
    width: float
    """Finger opening during the approach, metres."""
    transit: np.ndarray | None = None
    """Arm only: (M, 7) joint path from the current configuration to the pre-grasp."""
    approach: np.ndarray | None = None
    """Arm only: (A, 7) joint path of the straight approach, pre-grasp to grasp."""
    lift_path: np.ndarray | None = None
    """Arm only: (L, 7) joint path of the straight lift."""


def lift_pose(hand_goal: np.ndarray, cfg: GraspConfig) -> np.ndarray:
    """The hand pose ``lift_height`` straight above the grasp pose."""
    T = hand_goal.copy()
    T[2, 3] += cfg.lift_height
    return T


def flipped(g: Grasp) -> Grasp:
    """The same parallel-jaw grasp turned by 180 degrees about its approach axis (the fingers swap sides)."""
    q = np.asarray(g.quaternion, dtype=np.float64)
    T = pose_matrix(np.zeros(3), q / np.linalg.norm(q)) @ np.diag([-1.0, -1.0, 1.0, 1.0])
    return Grasp(np.asarray(g.position, dtype=np.float64).copy(), matrix_to_quat(T[:3, :3]), g.width)


def plan_grasp(world: GraspingWorld, g: Grasp) -> GraspPlan | str:
    """Plan a validated grasp: a :class:`GraspPlan`, or why it is infeasible.

    With ``GraspConfig.try_flipped`` the grasp turned by 180 degrees about its approach axis (the same
    grasp for the symmetric Panda hand, with the wrist camera on the other side) is planned as well
    when the row as given is infeasible.
    """
    plan = _plan_one(world, g)
    if isinstance(plan, GraspPlan) or not world.config.grasp.try_flipped:
        return plan
    other = _plan_one(world, flipped(g))
    return other if isinstance(other, GraspPlan) else f"{plan}; flipped by 180 degrees: {other}"


def _plan_one(world: GraspingWorld, g: Grasp) -> GraspPlan | str:
    cfg = world.config.grasp
    pre, hand_goal = grasp_hand_poses(g, cfg)
    top = lift_pose(hand_goal, cfg)
    width = float(min(g.width, MAX_WIDTH))
    if world.arm is None:
        why = _check_hand_sweeps(world, pre, hand_goal, top, width)
        return why or GraspPlan(pre, hand_goal, top, width)
    arm, margin = world.arm, world.config.motion.limit_margin
    sols = world.kin.ik_solutions(hand_goal, arm.q(), limit_margin=margin)[: cfg.grasp_ik_solutions]
    if len(sols) == 0:
        return "no IK solution for the grasp pose within the joint limits"
    reasons = []
    for q_grasp in sols:
        plan = _plan_arm_from(world, q_grasp, pre, hand_goal, top, width)
        if isinstance(plan, GraspPlan):
            return plan
        reasons.append(plan)
    more = f" (and {len(reasons) - 1} other IK solution(s) of the grasp pose: {'; '.join(sorted(set(reasons[1:])))})" if len(reasons) > 1 else ""
    return reasons[0] + more


def _plan_arm_from(world: GraspingWorld, q_grasp: np.ndarray, pre: np.ndarray, hand_goal: np.ndarray, top: np.ndarray, width: float) -> GraspPlan | str:
    """The arm's whole grasp motion through one grasp configuration, or why it is infeasible."""
    arm = world.arm
    hit = arm.collisions(q_grasp, world.obstacles, width=width)[0]
    if hit:
        return f"gripper at the grasp pose collides ({hit})"
    back, why = arm.straight_path(q_grasp, pre)
    if back is None:
        return f"approach path infeasible: {why}"
    approach = back[::-1]
    hit = arm.path_collision(approach, world.obstacles, width=width)
    if hit:
        return f"approach path collides ({hit})"
    lift, why = arm.straight_path(q_grasp, top)
    if lift is None:
        return f"lift path infeasible: {why}"
    others = [b for b in world.obstacles if b != world.target_id]
    hit = arm.path_collision(lift[1:], others, width=width)
    if hit:
        return f"lift path collides ({hit})"
    transit, why = world.plan_transit(approach[0])
    if transit is None:
        return f"path to the pre-grasp collides ({why})"
    return GraspPlan(pre, hand_goal, top, width, transit=transit, approach=approach, lift_path=lift)


def _check_hand_sweeps(world: GraspingWorld, pre: np.ndarray, hand_goal: np.ndarray, top: np.ndarray, width: float) -> str:
    """Free hand: '' when the approach (every 1 cm) and the lift (ignoring the target) are collision-free."""
    hand = world.hand
    others = [b for b in world.obstacles if b != world.target_id]
    sweeps = ((hand_goal, pre, world.obstacles, "grasp pose", "approach path"), (hand_goal, top, others, "lift start", "lift path"))
    try:
        hand.reset_fingers(width)
        for start, end, bodies, first, what in sweeps:
            n = max(2, int(np.ceil(np.linalg.norm(end[:3, 3] - start[:3, 3]) / 0.01)) + 1)
            for i, s in enumerate(np.linspace(0.0, 1.0, n)):
                T = start.copy()
                T[:3, 3] = start[:3, 3] + s * (end[:3, 3] - start[:3, 3])
                hand.teleport(T)
                for b in bodies:
                    pts = p.getClosestPoints(hand.body, b, 0.0, physicsClientId=world.client)
                    if pts:
                        part = "the camera housing" if pts[0][3] == hand.camera_link else "the hand"
                        where = f"at the {first}" if i == 0 else f"along the {what}"
                        return f"{part} collides with {world.body_labels.get(b, f'body {b}')} {where}"
        return ""
    finally:
        hand.park()


def execute_plan(world: GraspingWorld, plan: GraspPlan) -> tuple[Outcome, dict]:
    """Carry out a feasible plan and classify the outcome; details include the reason for every outcome."""
    cfg, dt, gripper = world.config.grasp, world.config.time_step, world.hand_driver
    details: dict = {}
    if world.arm is not None:
        rep = world.arm.follow(plan.transit, world.step, dt, watch=world.body_ids)
        if rep.disturbed:
            details["transit"] = "the arm touched the scene on the way to the pre-grasp"
    else:
        world.hand.teleport(plan.pre)
        world.hand.reset_fingers(plan.width)
    watch = ContactWatch(world.client, gripper, world.target_id)

    def stepw() -> None:
        world.step()
        watch.check()

    z0 = p.getBasePositionAndOrientation(world.target_id, physicsClientId=world.client)[0][2]
    gripper.command_fingers(plan.width, cfg.close_force)
    for _ in range(int(0.15 / dt)):
        stepw()
    _move(world, plan.grasp, plan.approach, stepw)
    off = _deviation(gripper.hand_pose(), plan.grasp)
    if off > cfg.approach_tolerance:
        details.update(touched=watch.touched, lift_height=0.0, final_width=gripper.width())
        details["note"] = f"execution deviated from the plan: the approach ended {off * 100:.1f} cm from the grasp pose"
        return Outcome.INVALID, details
    outcome, more = close_lift_classify(world.client, gripper, world.target_id, plan.lift, cfg, stepw, dt, watch, z0, plan.lift_path)
    details.update(more)
    return outcome, details


def _move(world: GraspingWorld, goal: np.ndarray, path: np.ndarray | None, step: Callable[[], None]) -> None:
    """Straight hand motion at the grasp speed: along the planned joint path (arm) or the constraint (hand)."""
    speed = world.config.grasp.approach_speed
    if path is None:
        world.hand_driver.move_hand_linear(goal, speed, step)
    else:
        world.arm.follow_timed(path, float(np.linalg.norm(goal[:3, 3] - world.hand_driver.hand_pose()[:3, 3])) / speed, step)


def _deviation(T: np.ndarray, planned: np.ndarray) -> float:
    """Distance (m) between a reached hand position and the planned one."""
    return float(np.linalg.norm(T[:3, 3] - planned[:3, 3]))


def close_lift_classify(
    client: int,
    gripper: HandDriver,
    target: int,
    top: np.ndarray,
    cfg: GraspConfig,
    step: Callable[[], None],
    dt: float,
    watch: "ContactWatch",
    z0: float,
    lift_path: np.ndarray | None = None,
) -> tuple[Outcome, dict]:
    """At the grasp pose: close, lift to ``top`` (along ``lift_path`` for the arm), hold; return the outcome and details."""
    gripper.command_fingers(0.0, cfg.close_force)
    for _ in range(int(cfg.close_time / dt)):
        step()
    dist = float(np.linalg.norm(top[:3, 3] - gripper.hand_pose()[:3, 3]))
    if lift_path is None:
        gripper.move_hand_linear(top, cfg.approach_speed, step)
    else:
        gripper.follow_timed(lift_path, dist / cfg.approach_speed, step)
    for _ in range(int(cfg.hold_time / dt)):
        step()
    rise = p.getBasePositionAndOrientation(target, physicsClientId=client)[0][2] - z0
    w = gripper.width()
    details: dict = dict(lift_height=float(rise), final_width=float(w), touched=watch.touched)
    off = _deviation(gripper.hand_pose(), top)
    if off > cfg.lift_tolerance:
        details["note"] = f"execution deviated from the plan: the lift ended {off * 100:.1f} cm from its planned pose"
        return Outcome.INVALID, details
    if w > cfg.max_width:
        details["note"] = f"fingers pushed past the {MAX_WIDTH} m limit (opening {w:.4f} m): not a grasp"
        return (Outcome.DROP if watch.touched else Outcome.FAIL), details
    if watch.fingers_in_contact() and rise >= cfg.success_lift and cfg.min_width < w:
        details["note"] = f"lifted {rise:.3f} m, held by both fingers (opening {w:.4f} m)"
        return Outcome.SUCCESS, details
    if not watch.touched:
        details["note"] = "the gripper never touched the target"
        return Outcome.FAIL, details
    details["note"] = f"touched the target but does not hold it (risen {rise:.3f} m, opening {w:.4f} m)"
    return Outcome.DROP, details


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
