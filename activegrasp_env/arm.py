"""The Franka Panda arm in a PyBullet client: state, collision checks and simulated joint motion."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pybullet as p

from .config import MotionConfig
from .hand_driver import MAX_WIDTH, HandDriver, link_index, link_name
from .kinematics import ARM_JOINTS, HOME_Q, PandaKinematics

HAND_LINK = 8
FINGER_JOINTS = (9, 10)
_ARM_FORCES = [87.0] * 4 + [12.0] * 3


@dataclass
class MotionReport:
    """What a simulated arm motion did."""

    ok: bool
    """True when the motion was executed (planned and carried out without touching the scene)."""
    reason: str = ""
    """Why it was refused or what went wrong."""
    joint_path_length: float = 0.0
    """Sum of absolute joint displacements along the path, radians."""
    hand_path_length: float = 0.0
    """Length of the hand's Cartesian path, metres."""
    sim_time: float = 0.0
    """Simulated seconds the motion took."""
    disturbed: bool = False
    """True when the arm touched a scene object during the motion."""


class PandaArm(HandDriver):
    """The Panda with a fixed base at the world origin; the ``panda_hand`` is its gripper."""

    def __init__(self, client: int, config: MotionConfig, kinematics: PandaKinematics, urdf: str, dt: float):
        self.client = client
        self.config = config
        self.kin = kinematics
        self.dt = dt
        """Physics time step, seconds (the world's); every simulated motion is timed with it."""
        self.body = p.loadURDF(
            urdf,
            basePosition=[0, 0, 0],
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS,
            physicsClientId=client,
        )
        self.hand_link = HAND_LINK
        self.finger_joints = FINGER_JOINTS
        if link_index(client, self.body, "panda_hand") != HAND_LINK or link_index(client, self.body, "panda_rightfinger") != FINGER_JOINTS[1]:
            raise RuntimeError(f"unexpected link order in {urdf}: panda_hand / fingers are not links {HAND_LINK} / {FINGER_JOINTS}")
        self.camera_link = link_index(client, self.body, "wrist_camera")
        # Links of the hand end (with the camera) that could hit the arm's own links: self-collision pairs.
        self._self_pairs = [(a, b) for a in (6, 7, 8, 9, 10) for b in (0, 1, 2)] + [(self.camera_link, b) for b in range(6)]
        self.body_labels: dict[int, str] = {}
        """Per obstacle body, how collision reasons name it (the world fills it: the table, each object)."""
        self.ignore_links: dict[int, tuple[int, ...]] = {}
        """Per obstacle body, robot links whose contact with it is expected (the base on the table)."""
        for j in FINGER_JOINTS:
            p.changeDynamics(self.body, j, lateralFriction=1.0, spinningFriction=0.002, physicsClientId=client)
        self.reset(HOME_Q, MAX_WIDTH)

    # -- state ---------------------------------------------------------------------------------------------
    def q(self) -> np.ndarray:
        """(7,) current arm joint positions."""
        return np.array([s[0] for s in p.getJointStates(self.body, range(ARM_JOINTS), physicsClientId=self.client)])

    def reset(self, q: np.ndarray, width: float) -> None:
        """Teleport the arm to a configuration and hold it there (no simulation)."""
        for j in range(ARM_JOINTS):
            p.resetJointState(self.body, j, float(q[j]), 0.0, physicsClientId=self.client)
        self.hold(q)
        self.reset_fingers(width)

    def hold(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Command the arm's joint motors to hold ``q`` (at velocity ``qd``, default 0); kept as :attr:`hold_command`."""
        self.hold_command = (np.array(q, dtype=np.float64), None if qd is None else np.array(qd, dtype=np.float64))
        p.setJointMotorControlArray(
            self.body,
            list(range(ARM_JOINTS)),
            p.POSITION_CONTROL,
            targetPositions=list(map(float, q)),
            targetVelocities=[0.0] * ARM_JOINTS if qd is None else list(map(float, qd)),
            forces=_ARM_FORCES,
            positionGains=[0.3] * ARM_JOINTS,
            velocityGains=[1.0] * ARM_JOINTS,
            physicsClientId=self.client,
        )

    # -- collision checks ------------------------------------------------------------------------------------
    def collisions(
        self, qs: np.ndarray, obstacles: Sequence[int], width: float | None = None, self_check: bool = True
    ) -> list[str]:
        """For each configuration, '' if collision-free against ``obstacles`` (and itself), else what it hits."""
        qs = np.atleast_2d(qs)
        saved = p.getJointStates(self.body, list(range(ARM_JOINTS)) + list(FINGER_JOINTS), physicsClientId=self.client)
        margin = self.config.collision_margin
        out = []
        try:
            if width is not None:
                for j in FINGER_JOINTS:
                    p.resetJointState(self.body, j, float(np.clip(width, 0, MAX_WIDTH)) / 2, 0.0, physicsClientId=self.client)
            for q in qs:
                for j in range(ARM_JOINTS):
                    p.resetJointState(self.body, j, float(q[j]), 0.0, physicsClientId=self.client)
                hit = ""
                for b in obstacles:
                    pts = p.getClosestPoints(self.body, b, margin, physicsClientId=self.client)
                    pts = [c for c in pts if c[3] not in self.ignore_links.get(b, ())]
                    if pts:
                        hit = f"{self._link(pts[0][3])} hits {self.body_labels.get(b, f'body {b}')}"
                        break
                if not hit and self_check:
                    for a, c in self._self_pairs:
                        if p.getClosestPoints(self.body, self.body, 0.0, a, c, physicsClientId=self.client):
                            hit = f"self-collision of {self._link(a)} and {self._link(c)}"
                            break
                out.append(hit)
        finally:
            joints = list(range(ARM_JOINTS)) + list(FINGER_JOINTS)
            for j, s in zip(joints, saved):
                p.resetJointState(self.body, j, s[0], s[1], physicsClientId=self.client)
        return out

    def _link(self, link: int) -> str:
        name = link_name(self.client, self.body, link)
        return "the camera housing" if link == self.camera_link else f"robot link {link} ({name})"

    def interpolate(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """(M, 7) configurations from q0 to q1 (inclusive) spaced at most ``check_resolution`` apart."""
        n = max(2, int(np.ceil(np.abs(q1 - q0).max() / self.config.check_resolution)) + 1)
        return q0 + np.linspace(0.0, 1.0, n)[:, None] * (q1 - q0)

    def path_collision(self, path: np.ndarray, obstacles: Sequence[int], width: float | None = None) -> str:
        """'' when every configuration of the path is collision-free, else the first collision found."""
        for q, hit in zip(path, self.collisions(path, obstacles, width)):
            if hit:
                return hit
        return ""

    # -- motion ------------------------------------------------------------------------------------------------
    def follow(
        self,
        waypoints: np.ndarray,
        step: Callable[[], None],
        dt: float,
        watch: Sequence[int] = (),
        duration: float | None = None,
    ) -> MotionReport:
        """Track a joint-space path through ``waypoints`` with smooth timing; flag contact with ``watch`` bodies."""
        cfg = self.config
        waypoints = np.atleast_2d(waypoints)
        seg = np.abs(np.diff(waypoints, axis=0)).max(axis=1) if len(waypoints) > 1 else np.zeros(0)
        # Time allotted per segment at the peak joint speed; smooth (cubic) progress along the whole path.
        seg_t = seg / cfg.max_joint_velocity
        total = max(cfg.min_duration, 1.5 * float(seg_t.sum())) if duration is None else duration
        cum = np.concatenate([[0.0], np.cumsum(seg_t)])
        cum = cum / cum[-1] if cum[-1] > 0 else np.linspace(0, 1, len(waypoints))
        n_steps = int(np.ceil(total / dt))
        hand0 = self.hand_pose()[:3, 3]
        hand_len, prev, disturbed = 0.0, hand0, False
        for i in range(1, n_steps + cfg.settle_steps + 1):
            s = min(1.0, i / n_steps)
            s = 3 * s * s - 2 * s * s * s
            k = min(int(np.searchsorted(cum, s, side="right")) - 1, len(waypoints) - 2) if len(waypoints) > 1 else 0
            if len(waypoints) > 1:
                a = (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-12)
                q = waypoints[k] + np.clip(a, 0, 1) * (waypoints[k + 1] - waypoints[k])
            else:
                q = waypoints[0]
            self.hold(q)
            step()
            if watch and i % 4 == 0:
                for b in watch:
                    if p.getContactPoints(self.body, b, physicsClientId=self.client):
                        disturbed = True
                        break
            if i % 8 == 0 or i == n_steps + cfg.settle_steps:
                cur = self.hand_pose()[:3, 3]
                hand_len += float(np.linalg.norm(cur - prev))
                prev = cur
        err = float(np.abs(self.q() - waypoints[-1]).max())
        return MotionReport(
            ok=not disturbed,
            reason="the arm touched the scene during the motion" if disturbed else ("" if err < 0.05 else f"tracking error {err:.3f} rad"),
            joint_path_length=float(np.abs(np.diff(waypoints, axis=0)).sum()),
            hand_path_length=hand_len,
            sim_time=(n_steps + cfg.settle_steps) * dt,
            disturbed=disturbed,
        )

    def straight_path(self, q_start: np.ndarray, goal: np.ndarray, spacing: float = 0.01) -> tuple[np.ndarray | None, str]:
        """Joint waypoints from ``q_start`` moving the hand in a straight line (fixed orientation) to ``goal``.

        Planned without moving anything: IK of every waypoint seeded at ``q_start``, inside the joint
        limits shrunk by ``MotionConfig.limit_margin`` (so tracking never runs into a limit), with no jump
        between neighbouring waypoints. Returns (path, '') or (None, why).
        """
        q_start = np.asarray(q_start, dtype=np.float64).reshape(7)
        start = self.kin.fk(q_start)[0]
        d = goal[:3, 3] - start[:3, 3]
        n = max(2, int(np.ceil(np.linalg.norm(d) / spacing)) + 1)
        targets = np.repeat(np.asarray(goal, dtype=np.float64)[None], n, axis=0)
        targets[:, :3, 3] = start[:3, 3] + np.linspace(0, 1, n)[:, None] * d
        res = self.kin.ik(targets[1:], q_start, retries=1, limit_margin=self.config.limit_margin)
        if not res.ok.all():
            k = int(np.argmin(res.ok))
            inside = self.kin.ik(targets[1 + k : 2 + k], q_start, retries=1, enforce_limits=False)
            why = "a joint limit" if inside.ok[0] else "no IK solution"
            return None, f"{why} after {k * spacing * 100:.0f} cm of the {np.linalg.norm(d) * 100:.0f} cm straight-line path"
        path = np.vstack([q_start, res.q])
        jump = np.abs(np.diff(path, axis=0)).max()
        if jump > self.config.max_path_jump:
            return None, f"IK along the straight-line path jumps between branches ({jump:.2f} rad)"
        return path, ""

    def move_hand_linear(self, goal: np.ndarray, speed: float, step: Callable[[], None]) -> bool:
        """Move the hand in a straight line to a world-from-hand pose at ``speed`` m/s (True if IK allowed it)."""
        path, _ = self.straight_path(self.q(), goal)
        if path is None:
            return False
        self.follow_timed(path, float(np.linalg.norm(goal[:3, 3] - self.hand_pose()[:3, 3])) / speed, step)
        return True

    def follow_timed(self, path: np.ndarray, duration: float, step: Callable[[], None]) -> MotionReport:
        """Track a planned joint path in ``duration`` simulated seconds (at least 0.2 s), stepping with the world's dt."""
        return self.follow(path, step, self.dt, duration=max(0.2, duration))
