"""The simulated world: one PyBullet client with a table, the Franka Panda (or a free hand) and clutter.

A :class:`World` owns its own DIRECT physics client (no global state, several worlds per process).
Every scene is built into a freshly reset simulation, so a scene's state depends only on its
description: the same seed (or the same scene file) and the same actions give bitwise-identical
observations and outcomes, whatever the world did before.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pybullet as p

from .camera import Camera, validate_pose
from .config import WorldConfig
from .geometry import invert, pose_matrix
from .grasping import GraspPlan, as_grasps, execute_plan, is_padding, make_result, plan_grasp, validate_grasp
from .gripper import MAX_WIDTH
from .hand import FreeHand
from .kinematics import HOME_Q, PandaKinematics
from .objects import ObjectSet, get_object_set, load_object
from .robot import MotionReport, PandaArm
from .scene import Scene, SceneObject
from .types import Grasp, GraspResult, Outcome, RGBDView
from .urdf import arm_urdf, hand_urdf


EGL_BUILDS_PER_CLIENT = 10
"""PyBullet's EGL renderer plugin keeps the visual data of every body ever loaded (about 5.6 MB per Panda
load, even across ``resetSimulation`` and ``removeBody``) and crashes when reloaded into the same client.
With ``renderer="egl"`` a world therefore moves to a fresh client (and plugin) every this many scene
builds, which frees that memory. Every scene is built into a fresh simulation anyway, so nothing else
changes."""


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
        self._build()

    # -- construction ---------------------------------------------------------------------------------------
    def _build(self) -> None:
        """Reset the simulation to an empty table with the gripper at home."""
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
            self.gripper = self.arm
        else:
            self.arm = None
            self.hand = FreeHand(cl, cfg.time_step, self._urdf)
            self.gripper = self.hand
        self.body_ids = []
        self.body_labels.clear()
        self.body_labels[self.table_id] = "the table"
        self.scene = None
        self.sim_time = 0.0
        self._build_count += 1

    def _reconnect(self) -> None:
        """A fresh physics client (and EGL plugin) for this world; see :data:`EGL_BUILDS_PER_CLIENT`."""
        self.camera.close()
        p.disconnect(physicsClientId=self.client)
        self.client = p.connect(p.DIRECT)
        self.camera = Camera(self.client, self.config.camera)
        self._builds_on_client = 0

    def _load_objects(self, objs: Sequence[SceneObject]) -> None:
        for o in objs:
            spec = self._spec(o.name, o.scale)
            b = self._load(spec, o.position, o.orientation)
            p.resetBasePositionAndOrientation(b, o.position, o.orientation, physicsClientId=self.client)
            self.body_labels[b] = f"object {len(self.body_ids)} ({o.name})"
            self.body_ids.append(b)

    def _load(self, spec, position, orientation) -> int:
        b = load_object(self.client, spec, position, orientation)
        # Sleeping (deactivation) timers are not part of PyBullet's saved state: with sleeping on,
        # a restored state would not continue exactly as the original did.
        p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=self.client)
        return b

    def _spec(self, name: str, scale: float):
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
        self._build()
        self._load_objects(scene.objects)
        self.scene = scene

    def generate_scene(self, seed: int | np.random.Generator) -> Scene:
        """Drop objects one after another into the region, settle, replace strays; load and return the scene."""
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        sc = self.config.scene
        self._build()
        names = self.objects.names()
        placed: list[tuple[int, str, float]] = []
        drops, settle_time = 0, 0.0
        cx, cy = sc.region_center
        sx, sy = sc.region_size
        while len(placed) < sc.num_objects:
            drops += 1
            if drops > sc.num_objects * sc.max_attempts_factor:
                raise RuntimeError(f"could not place {sc.num_objects} objects after {drops - 1} drops")
            used = {n for _, n, _ in placed}
            free = [n for n in names if n not in used] or names
            name = free[int(rng.integers(len(free)))]
            spec = self.objects.spec(name)
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            xy = [cx + rng.uniform(-sx / 2, sx / 2), cy + rng.uniform(-sy / 2, sy / 2)]
            top = max([p.getAABB(b, physicsClientId=self.client)[1][2] for b, _, _ in placed] + [0.0])
            radius = 0.5 * float(np.linalg.norm(spec.extents)) if spec.extents else 0.1
            b = self._load(spec, [xy[0], xy[1], top + sc.drop_height + radius], q.tolist())
            placed.append((b, name, spec.scale))
            settle_time += self._settle([x for x, _, _ in placed])
            for entry in list(placed):
                (x, y, z), _ = p.getBasePositionAndOrientation(entry[0], physicsClientId=self.client)
                m = sc.keep_region_margin
                if abs(x - cx) > sx / 2 + m or abs(y - cy) > sy / 2 + m or z < -0.02:
                    p.removeBody(entry[0], physicsClientId=self.client)
                    placed.remove(entry)
        objs = []
        for b, name, scale in placed:
            pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=self.client)
            objs.append(SceneObject(name, float(scale), tuple(map(float, pos)), tuple(map(float, orn))))
        scene = Scene(
            object_set=self.objects.name,
            objects=tuple(objs),
            target=int(rng.integers(len(objs))),
            seed=None if isinstance(seed, np.random.Generator) else int(seed),
            meta={"drops": drops, "settle_sim_time": round(settle_time, 3)},
        )
        self.load_scene(scene)
        return scene

    def single_object_scene(self, name: str, xy: Sequence[float] = (0.5, 0.0), yaw: float = 0.0, upright: bool = True) -> Scene:
        """Place one object (resting in its URDF orientation turned by ``yaw``) on the table, settle and load it."""
        spec = self.objects.spec(name)
        self._build()
        q = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]) if upright else np.array([0.7071068, 0.0, 0.0, 0.7071068])
        h = (max(spec.extents) if spec.extents else 0.2) / 2 + 0.01
        b = self._load(spec, [xy[0], xy[1], h], q.tolist())
        self._settle([b])
        pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=self.client)
        scene = Scene(self.objects.name, (SceneObject(name, float(spec.scale), tuple(map(float, pos)), tuple(map(float, orn))),), 0)
        self.load_scene(scene)
        return scene

    def reset(self, seed: int, target: int | None = None) -> Scene:
        """Generate (from ``seed``) and load a clutter scene; ``target`` overrides the seeded target index."""
        scene = self.generate_scene(seed)
        if target is not None:
            scene = scene.with_target(target)
            self.scene = scene
        return scene

    def _settle(self, bodies: Sequence[int]) -> float:
        """Step until every body is at rest; past the time-out, damp residual motion (rolling) by zeroing velocities."""
        sc, dt = self.config.scene, self.config.time_step
        n_max, n, assists = int(sc.settle_timeout / dt), 0, 0
        while True:
            for _ in range(10):
                p.stepSimulation(physicsClientId=self.client)
            n += 10
            if n * dt >= 0.1 and all(self._at_rest(b) for b in bodies):
                break
            if n >= n_max:
                if assists >= sc.max_assists:
                    break
                assists += 1
                n_max = n + int(0.25 / dt)
                for b in bodies:
                    p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self.sim_time += n * dt
        return n * dt

    def _at_rest(self, body: int) -> bool:
        v, w = p.getBaseVelocity(body, physicsClientId=self.client)
        sc = self.config.scene
        return float(np.linalg.norm(v)) < sc.settle_linear_velocity and float(np.linalg.norm(w)) < sc.settle_angular_velocity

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
        """Advance the physics by n fixed time steps."""
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.sim_time += n * self.config.time_step

    def _step1(self) -> None:
        p.stepSimulation(physicsClientId=self.client)
        self.sim_time += self.config.time_step

    # -- camera -----------------------------------------------------------------------------------------------
    def render(self, world_from_camera: np.ndarray) -> RGBDView:
        """Render the wrist camera's view from any OpenCV world-from-camera pose (no arm motion)."""
        tid = self.body_ids[self.scene.target] if self.scene is not None else None
        return self.camera.render(world_from_camera, tid)

    def camera_pose(self) -> np.ndarray:
        """Current world-from-camera pose of the wrist camera."""
        return self.gripper.hand_pose() @ self.hand_from_camera

    def capture(self) -> RGBDView:
        """Render the wrist camera at its current pose."""
        return self.render(self.camera_pose())

    # -- arm motion -------------------------------------------------------------------------------------------
    def _require_arm(self) -> PandaArm:
        if self.arm is None:
            raise RuntimeError("this world has a free-floating hand (gripper='free_hand'): there is no arm to move")
        return self.arm

    @property
    def obstacles(self) -> list[int]:
        """Bodies the arm must not touch: the table and every object."""
        return [self.table_id, *self.body_ids]

    def plan_views(self, camera_poses: np.ndarray, free_roll: bool = True) -> ViewPlan:
        """Batched IK and final-configuration collision checks (arm and camera housing) for (N, 4, 4) camera poses.

        With ``free_roll`` the roll about each pose's optical axis is free: ``MotionConfig.view_roll_samples``
        rolls are tried (0 first), and the plan reports the pose and roll actually reachable.
        """
        arm = self._require_arm()
        poses = np.asarray(camera_poses, dtype=np.float64).reshape(-1, 4, 4)
        for i, T in enumerate(poses):
            validate_pose(T, f"camera pose {i}")
        n = len(poses)
        rolls = roll_order(self.config.motion.view_roll_samples if free_roll else 1)
        q, used = np.zeros((n, 7)), np.zeros(n)
        reasons = ["no IK solution within joint limits" + (f" for any of {len(rolls)} camera rolls" if len(rolls) > 1 else "")] * n
        pending = np.arange(n)
        for batch in (rolls[:1], rolls[1:]):  # the requested roll for all first; other rolls only where needed
            if len(pending) == 0 or len(batch) == 0:
                continue
            targets = np.stack([rolled(poses[i], r) for i in pending for r in batch]) @ self.camera_from_hand
            ik = self.kin.ik(targets, arm.q(), retries=self.config.motion.view_ik_retries)
            ok = ik.ok.reshape(len(pending), len(batch))
            sols = ik.q.reshape(len(pending), len(batch), 7)
            still = []
            for row, i in enumerate(pending):
                hit = ""
                for col in np.nonzero(ok[row])[0]:
                    hit = arm.collisions(sols[row, col], self.obstacles, self_check=True)[0]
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

    def plan_transit(self, q_goal: np.ndarray) -> tuple[np.ndarray | None, str]:
        """A collision-checked joint-space path from the current configuration to ``q_goal`` (direct, or through home)."""
        arm = self._require_arm()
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
        return self.arm.follow(path, self._step1, self.config.time_step, watch=self.body_ids)

    def move_camera_to(self, world_from_camera: np.ndarray, free_roll: bool = True) -> MotionReport:
        """Move the arm so the wrist camera reaches a world-from-camera pose (refused if unreachable or colliding).

        With ``free_roll`` the camera may reach the pose turned about its optical axis (see :meth:`plan_views`);
        :meth:`camera_pose` then gives the pose reached.
        """
        plan = self.plan_views(np.asarray(world_from_camera)[None], free_roll=free_roll)
        if not plan.reachable[0]:
            return MotionReport(False, f"camera pose not reachable: {plan.reasons[0]}")
        return self.move_to_configuration(plan.q[0])

    # -- grasping ---------------------------------------------------------------------------------------------
    def execute_grasps(self, grasps: Grasp | Sequence[Grasp] | np.ndarray | None) -> GraspResult:
        """Execute the first row of a ranked list whose whole motion the planner accepts, and classify the outcome.

        See :mod:`activegrasp_env.grasping` for the sequence; ``GraspResult.reason`` says why for every outcome.
        """
        if self.scene is None:
            raise RuntimeError("no scene loaded: call reset(seed) or load_scene(scene) first")
        cands = [g for g in as_grasps(grasps)]
        if not cands or all(is_padding(g) for g in cands):
            return make_result(Outcome.INVALID, None, {}, [], 0.0, reason="no grasp given")
        rejections: list[str] = []
        t0 = self.sim_time
        for i, g in enumerate(cands):
            if is_padding(g):
                rejections.append("padding row")
                continue
            plan = validate_grasp(g, self.config.table, self.config.grasp) or plan_grasp(self, g)
            if isinstance(plan, GraspPlan):
                outcome, details = execute_plan(self, plan)
                return make_result(outcome, i, details, rejections, self.sim_time - t0)
            rejections.append(plan)
        return make_result(Outcome.INVALID, None, {}, rejections, self.sim_time - t0, reason="every grasp was rejected by the planner")

    # -- state ------------------------------------------------------------------------------------------------
    def save_state(self) -> WorldState:
        """Snapshot the full simulation state in memory (valid until the next scene is loaded).

        Restoring a state saved right after a scene was loaded reproduces the original continuation
        bitwise; see :meth:`restore_state` for states saved mid-contact.
        """
        sid = p.saveState(physicsClientId=self.client)
        return WorldState(
            sid,
            self._build_count,
            arm_q=None if self.arm is None else self.arm.q(),
            arm_command=None if self.arm is None else self.arm.hold_command,
            hand_target=None if self.hand is None else self.hand.drive_target.copy(),
            finger_command=self.gripper.finger_command,
            sim_time=self.sim_time,
        )

    def restore_state(self, state: WorldState) -> None:
        """Return to a snapshot taken by :meth:`save_state` in the current scene."""
        if state.build != self._build_count:
            raise ValueError("this state belongs to an earlier scene of the world; states are valid until the next reset")
        # PyBullet's restoreState does not drop the contact cache built since the snapshot, so the
        # continuation would warm-start from stale contacts. Separating every body and running collision
        # detection clears that cache first: a state saved at scene load then continues bitwise as the
        # original did (one saved mid-contact continues to within ~1e-6 m).
        movable = list(self.body_ids) + ([self.hand.body] if self.hand is not None else [])
        for i, b in enumerate(movable):
            p.resetBasePositionAndOrientation(b, [100.0 + 3.0 * i, 100.0, 100.0], [0, 0, 0, 1], physicsClientId=self.client)
        p.performCollisionDetection(physicsClientId=self.client)
        p.restoreState(state.state_id, physicsClientId=self.client)
        # Motor commands are not part of PyBullet's state: re-issue the ones in force at the snapshot.
        if self.arm is not None:
            self.arm._hold(*state.arm_command)
        if self.hand is not None:
            self.hand._drive(state.hand_target)
        self.gripper.command_fingers(*state.finger_command)
        self.sim_time = state.sim_time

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
