"""The simulated world: one PyBullet client with a table, the Franka Panda (or a free hand) and clutter.

A :class:`World` owns its own DIRECT physics client (no global state, several worlds per process).
Every scene is built into a freshly reset simulation, so a scene's state depends only on its
description: the same seed (or the same scene file) and the same actions give bitwise-identical
observations and outcomes, whatever the world did before.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pybullet as p

from .arm import MotionReport, PandaArm
from .camera import Camera
from .config import WorldConfig
from .free_hand import FreeHand
from .geometry import invert, pose_matrix
from .grasp_execution import (GraspPlan, as_grasps, execute_plan, grasp_form_error, is_padding, make_result, plan_grasp,
                              precheck_grasp, rows_as_grasps)
from .kinematics import HOME_Q, PandaKinematics
from .objects import ObjectSet, ObjectSpec, get_object_set, load_object
from .scene import Scene, SceneObject
from .scene_generation import generate_scene, single_object_scene
from .snapshots import WorldState, restore_state, save_state
from .types import Grasp, GraspResult, Outcome, RGBDView
from .urdf import arm_urdf, hand_urdf
from .view_planning import ViewPlan, plan_views


EGL_BUILDS_PER_CLIENT = 10
"""PyBullet's EGL renderer plugin keeps the visual data of every body ever loaded (about 5.6 MB per Panda
load, even across ``resetSimulation`` and ``removeBody``) and crashes when reloaded into the same client.
With ``renderer="egl"`` a world therefore moves to a fresh client (and plugin) every this many scene
builds, which frees that memory. Every scene is built into a fresh simulation anyway, so nothing else
changes."""


class World:
    """A PyBullet world for active grasping; see the module docstring."""

    def __init__(self, config: WorldConfig | None = None, object_set: ObjectSet | None = None):
        self.config = config or WorldConfig()
        self.client = p.connect(p.DIRECT)
        self.objects: ObjectSet = object_set or get_object_set(self.config.object_set, **self.config.object_set_kwargs)
        self.kin = PandaKinematics(
            self.config.motion.ik_retries,
            self.config.motion.ik_iterations,
            self.config.motion.ik_pos_tolerance,
            self.config.motion.ik_rot_tolerance,
        )
        c = self.config.camera
        self.hand_from_camera = pose_matrix(np.array(c.hand_from_camera_xyz), np.array([0.0, 0.0, 0.0, 1.0]))
        self.camera_from_hand = invert(self.hand_from_camera)
        make_urdf = arm_urdf if self.config.gripper == "arm" else hand_urdf
        self._urdf = make_urdf(c.hand_from_camera_xyz, c.body_size)  # the robot with the camera housing
        self.camera = Camera(self.client, c)  # once per client: the EGL plugin is loaded once, unloaded at close
        self._builds_on_client = 0
        self._build_count = 0
        self.scene: Scene | None = None
        self.body_ids: list[int] = []
        self.body_labels: dict[int, str] = {}
        """How collision reasons name each body: 'the table', 'object 3 (banana)'."""
        self.sim_time = 0.0
        self.build()

    # -- construction ---------------------------------------------------------------------------------------
    def build(self) -> None:
        """Reset the simulation to an empty table with the gripper at home (no scene loaded; bumps
        :attr:`build_count`, which ends the validity of every saved state)."""
        if self.camera.config.renderer == "egl" and self._builds_on_client >= EGL_BUILDS_PER_CLIENT:
            self._reconnect()
        self._builds_on_client += 1
        cl, cfg = self.client, self.config
        p.resetSimulation(physicsClientId=cl)
        p.setGravity(0, 0, cfg.gravity, physicsClientId=cl)
        p.setPhysicsEngineParameter(
            fixedTimeStep=cfg.time_step, numSolverIterations=cfg.solver_iterations, deterministicOverlappingPairs=1, physicsClientId=cl
        )
        t = cfg.table
        half = [(t.x_range[1] - t.x_range[0]) / 2, (t.y_range[1] - t.y_range[0]) / 2, t.thickness / 2]
        centre = [(t.x_range[1] + t.x_range[0]) / 2, (t.y_range[1] + t.y_range[0]) / 2, -t.thickness / 2]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cl)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.72, 0.6, 0.45, 1.0], physicsClientId=cl)
        self.table_id = p.createMultiBody(0, col, vis, centre, physicsClientId=cl)
        p.changeDynamics(self.table_id, -1, lateralFriction=t.lateral_friction, physicsClientId=cl)
        if cfg.gripper == "arm":
            self.arm: PandaArm | None = PandaArm(cl, cfg.motion, self.kin, self._urdf, cfg.time_step)
            self.arm.ignore_links[self.table_id] = (-1,)  # the base stands on the table
            self.arm.body_labels = self.body_labels
            self.hand: FreeHand | None = None
            self.hand_driver = self.arm
        else:
            self.arm = None
            self.hand = FreeHand(cl, cfg.time_step, self._urdf)
            self.hand_driver = self.hand
        self.body_ids = []
        self.body_labels.clear()
        self.body_labels[self.table_id] = "the table"
        self.scene = None
        self.sim_time = 0.0
        self._build_count += 1

    @property
    def build_count(self) -> int:
        """How many times the simulation was built (:meth:`build`): a saved state belongs to one build."""
        return self._build_count

    def _reconnect(self) -> None:
        """A fresh physics client (and EGL plugin) for this world; see :data:`EGL_BUILDS_PER_CLIENT`."""
        self.camera.close()
        p.disconnect(physicsClientId=self.client)
        self.client = p.connect(p.DIRECT)
        self.camera = Camera(self.client, self.config.camera)
        self._builds_on_client = 0

    def _load_objects(self, objs: Sequence[SceneObject]) -> None:
        for o in objs:
            spec = self.object_spec(o.name, o.scale)
            b = self.load_body(spec, o.position, o.orientation)
            p.resetBasePositionAndOrientation(b, o.position, o.orientation, physicsClientId=self.client)
            self.body_labels[b] = f"object {len(self.body_ids)} ({o.name})"
            self.body_ids.append(b)

    def load_body(self, spec: ObjectSpec, position: Sequence[float], orientation: Sequence[float]) -> int:
        """Load an object into the simulation at a pose (xyz, quaternion xyzw), never sleeping; its body id.

        The body is not part of the scene (:attr:`body_ids`) until a scene that holds it is loaded."""
        b = load_object(self.client, spec, position, orientation)
        # Sleeping (deactivation) timers are not part of PyBullet's saved state: with sleeping on,
        # a restored state would not continue exactly as the original did.
        p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=self.client)
        return b

    def object_spec(self, name: str, scale: float) -> ObjectSpec:
        """The spec of object ``name`` of this world's object set, at ``scale``."""
        spec = self.objects.spec(name)
        if abs(spec.scale - scale) > 1e-12:
            from dataclasses import replace

            spec = replace(spec, scale=scale)
        return spec

    # -- scenes ---------------------------------------------------------------------------------------------
    def load_scene(self, scene: Scene) -> None:
        """Build the given scene into a fresh simulation (the identical state every time)."""
        if scene.object_set != self.objects.name:
            raise ValueError(f"scene uses object set {scene.object_set!r} but this world has {self.objects.name!r}")
        self.build()
        self._load_objects(scene.objects)
        self.scene = scene

    def generate_scene(self, seed: int | np.random.Generator) -> Scene:
        """Drop objects one after another into the region, settle, replace strays; load and return the scene."""
        scene = generate_scene(self, seed)
        self.load_scene(scene)
        return scene

    def single_object_scene(self, name: str, xy: Sequence[float] = (0.5, 0.0), yaw: float = 0.0, upright: bool = True) -> Scene:
        """Place one object (resting in its URDF orientation turned by ``yaw``) on the table, settle and load it."""
        scene = single_object_scene(self, name, xy, yaw, upright)
        self.load_scene(scene)
        return scene

    def reset(self, seed: int, target: int | None = None) -> Scene:
        """Generate (from ``seed``) and load a clutter scene; ``target`` overrides the seeded target index."""
        scene = self.generate_scene(seed)
        if target is not None:
            scene = scene.with_target(target)
            self.scene = scene
        return scene

    # -- queries ----------------------------------------------------------------------------------------------
    @property
    def target_id(self) -> int:
        """Body id of the target object (privileged simulator fact)."""
        if self.scene is None:
            raise RuntimeError("no scene loaded: call reset(seed) or load_scene(scene) first")
        return self.body_ids[self.scene.target]

    def object_poses(self) -> list[tuple[str, np.ndarray]]:
        """(name, world-from-object 4x4) of every scene object, in scene order (privileged)."""
        out = []
        for b, o in zip(self.body_ids, self.scene.objects if self.scene else ()):
            pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=self.client)
            out.append((o.name, pose_matrix(np.array(pos), np.array(orn))))
        return out

    def target_position(self) -> np.ndarray:
        """World position of the target's axis-aligned bounding-box centre (privileged)."""
        lo, hi = p.getAABB(self.target_id, physicsClientId=self.client)
        return (np.array(lo) + np.array(hi)) / 2

    def step(self, n: int = 1) -> None:
        """Advance the physics by n fixed time steps (``step`` itself is the one-step callback motions take)."""
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.sim_time += n * self.config.time_step

    # -- camera -----------------------------------------------------------------------------------------------
    def render(self, world_from_camera: np.ndarray) -> RGBDView:
        """Render the wrist camera's view from any OpenCV world-from-camera pose (no arm motion)."""
        tid = self.body_ids[self.scene.target] if self.scene is not None else None
        return self.camera.render(world_from_camera, tid)

    def camera_pose(self) -> np.ndarray:
        """Current world-from-camera pose of the wrist camera."""
        return self.hand_driver.hand_pose() @ self.hand_from_camera

    def capture(self) -> RGBDView:
        """Render the wrist camera at its current pose."""
        return self.render(self.camera_pose())

    # -- arm motion -------------------------------------------------------------------------------------------
    def require_arm(self) -> PandaArm:
        """The arm; RuntimeError for a world with a free-floating hand."""
        if self.arm is None:
            raise RuntimeError("this world has a free-floating hand (gripper='free_hand'): there is no arm to move")
        return self.arm

    @property
    def obstacles(self) -> list[int]:
        """Bodies the arm must not touch: the table and every object."""
        return [self.table_id, *self.body_ids]

    def plan_views(self, camera_poses: np.ndarray, free_roll: bool = True) -> ViewPlan:
        """Reachability of (N, 4, 4) camera poses, the roll about each optical axis free (see :mod:`.view_planning`)."""
        return plan_views(self, camera_poses, free_roll)

    def plan_transit(self, q_goal: np.ndarray) -> tuple[np.ndarray | None, str]:
        """A collision-checked joint-space path from the current configuration to ``q_goal`` (direct, or through home)."""
        arm = self.require_arm()
        q_goal = np.asarray(q_goal, dtype=np.float64).reshape(7)
        if not np.all(np.isfinite(q_goal)) or not self.kin.within_limits(q_goal)[0]:
            return None, "goal configuration is not finite or outside the joint limits"
        q0 = arm.q()
        candidates = [arm.interpolate(q0, q_goal), np.vstack([arm.interpolate(q0, HOME_Q), arm.interpolate(HOME_Q, q_goal)[1:]])]
        hits = []
        for path in candidates:
            hit = arm.path_collision(path, self.obstacles, width=arm.width())
            if not hit:
                return path, ""
            hits.append(hit)
        return None, f"every joint-space path collides with the scene: {hits[0]}"

    def move_to_configuration(self, q_goal: np.ndarray) -> MotionReport:
        """Simulate a collision-checked joint-space motion to ``q_goal`` (directly, or through home)."""
        path, why = self.plan_transit(q_goal)
        if path is None:
            return MotionReport(False, why)
        return self.arm.follow(path, self.step, self.config.time_step, watch=self.body_ids)

    def move_camera_to(self, world_from_camera: np.ndarray, free_roll: bool = True, nearest_roll: bool = False) -> MotionReport:
        """Move the arm so the wrist camera reaches a world-from-camera pose (refused if unreachable or colliding).

        With ``free_roll`` the camera may reach the pose turned about its optical axis (see :meth:`plan_views`);
        with ``nearest_roll`` too, the reachable roll nearest the current configuration (the shortest motion)
        rather than the pose as given when it is reachable. :meth:`camera_pose` then gives the pose reached.
        """
        plan = plan_views(self, np.asarray(world_from_camera)[None], free_roll=free_roll, nearest_roll=nearest_roll)
        if not plan.reachable[0]:
            return MotionReport(False, f"camera pose not reachable: {plan.reasons[0]}")
        return self.move_to_configuration(plan.q[0])

    # -- grasping ---------------------------------------------------------------------------------------------
    def execute_grasps(self, grasps: Grasp | Sequence[Grasp] | np.ndarray | None) -> GraspResult:
        """Execute the first row of a ranked list whose whole motion the planner accepts, and classify the outcome.

        See :mod:`activegrasp_env.grasp_execution` for the sequence; ``GraspResult.reason`` says why for every
        outcome. A malformed row (wrong lengths, NaN or inf mixed with numbers) is rejected with the reason.
        """
        self._require_scene()
        return self._execute(as_grasps(grasps), checked=False)

    def execute_grasp_rows(self, rows: np.ndarray) -> GraspResult:
        """:meth:`execute_grasps` of (N, 8) float64 rows whose form is checked already, each finite or all NaN
        (padding), as the env's action parser (:func:`activegrasp_env.actions.grasp_rows`) gives them: their form
        is trusted (only the array's shape is asserted)."""
        self._require_scene()
        assert isinstance(rows, np.ndarray) and rows.ndim == 2 and rows.shape[1] == 8, "rows must be (N, 8)"
        return self._execute(rows_as_grasps(rows), checked=True)

    def _require_scene(self) -> None:
        if self.scene is None:
            raise RuntimeError("no scene loaded: call reset(seed) or load_scene(scene) first")

    def _execute(self, cands: list[Grasp], checked: bool) -> GraspResult:
        """The first executable candidate's outcome; ``checked``: the candidates' form is known to be right."""
        if not cands or all(is_padding(g) for g in cands):
            return make_result(Outcome.INVALID, None, {}, [], 0.0, reason="no grasp given")
        rejections: list[str] = []
        t0 = self.sim_time
        for i, g in enumerate(cands):
            if is_padding(g):
                rejections.append("padding row")
                continue
            why = "" if checked else grasp_form_error(g)
            plan = why or precheck_grasp(g, self.config.table, self.config.grasp) or plan_grasp(self, g)
            if isinstance(plan, GraspPlan):
                outcome, details = execute_plan(self, plan)
                return make_result(outcome, i, details, rejections, self.sim_time - t0)
            rejections.append(plan)
        return make_result(Outcome.INVALID, None, {}, rejections, self.sim_time - t0, reason="every grasp was rejected by the planner")

    # -- state ------------------------------------------------------------------------------------------------
    def save_state(self) -> WorldState:
        """Snapshot the full simulation state in memory (valid until the next scene is loaded; see :mod:`.snapshots`)."""
        return save_state(self)

    def restore_state(self, state: WorldState) -> None:
        """Return to a snapshot taken by :meth:`save_state` in the current scene."""
        restore_state(self, state)

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client is not None and self.client >= 0:
            try:
                self.camera.close()
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover
        try:
            self.close()
        except Exception:
            pass
