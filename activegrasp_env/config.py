"""Configuration dataclasses of the simulated world; every field is documented and has a default."""
from __future__ import annotations

from dataclasses import dataclass, field

RENDERERS = ("tiny", "egl")
GRIPPERS = ("arm", "free_hand")


@dataclass(frozen=True)
class CameraConfig:
    """The wrist RGB-D camera."""

    width: int = 256
    """Image width in pixels (>= 256). 256 was chosen by measurement: see docs/speed.md, "World speed"."""
    height: int = 256
    """Image height in pixels (>= 256)."""
    fov_y_deg: float = 60.0
    """Vertical field of view, degrees."""
    near: float = 0.05
    """Near clipping plane, metres (closer surfaces are not seen)."""
    far: float = 2.0
    """Far clipping plane, metres; pixels beyond it get depth = inf."""
    renderer: str = "tiny"
    """``"tiny"`` (PyBullet's TinyRenderer, CPU, deterministic) or ``"egl"`` (OpenGL through EGL)."""
    hand_from_camera_xyz: tuple[float, float, float] = (0.065, 0.0, 0.035)
    """Camera position in the ``panda_hand`` frame, metres (beside the fingers, looking along +z)."""
    light_direction: tuple[float, float, float] = (0.4, -0.3, 1.0)
    """Fixed light direction (world frame) for TinyRenderer shading."""
    body_size: tuple[float, float, float] = (0.03, 0.09, 0.025)
    """Size (x, y, z in the hand frame), metres, of the camera housing: a box fixed to the hand whose front
    face is centred on the lens (about a RealSense D435). It takes part in every collision check and in the
    physics, so no view or grasp can put the camera inside an object or the table."""

    def __post_init__(self) -> None:
        if self.width < 256 or self.height < 256:
            raise ValueError(f"camera resolution must be at least 256x256, got {self.width}x{self.height}")
        if self.renderer not in RENDERERS:
            raise ValueError(f"renderer must be one of {RENDERERS}, got {self.renderer!r}")
        if not 0 < self.near < self.far:
            raise ValueError(f"need 0 < near < far, got near={self.near}, far={self.far}")
        if len(self.body_size) != 3 or min(self.body_size) <= 0:
            raise ValueError(f"body_size must be three positive lengths (m), got {self.body_size}")


@dataclass(frozen=True)
class TableConfig:
    """The table; its top surface is the plane z = 0 of the world frame."""

    x_range: tuple[float, float] = (-0.25, 1.0)
    """Table extent along x (the robot base sits at the origin), metres."""
    y_range: tuple[float, float] = (-0.6, 0.6)
    """Table extent along y, metres."""
    thickness: float = 0.05
    """Thickness of the table top, metres."""
    lateral_friction: float = 0.6
    """Friction coefficient of the table surface."""


@dataclass(frozen=True)
class SceneConfig:
    """How clutter scenes are generated."""

    num_objects: int = 10
    """Objects per scene."""
    region_center: tuple[float, float] = (0.5, 0.0)
    """Centre (x, y) of the rectangular drop region in front of the robot, metres."""
    region_size: tuple[float, float] = (0.30, 0.30)
    """Size (x, y) of the drop region, metres."""
    keep_region_margin: float = 0.10
    """Objects that settle farther than this outside the drop region are removed and replaced."""
    drop_height: float = 0.05
    """Clearance between an object's lowest point and the top of the pile when dropped, metres."""
    settle_linear_velocity: float = 0.01
    """An object is at rest when its linear speed is below this (m/s) ..."""
    settle_angular_velocity: float = 0.1
    """... and its angular speed below this (rad/s)."""
    settle_timeout: float = 1.0
    """Simulated seconds to wait for the pile to come to rest after each drop, before assisting."""
    max_assists: int = 3
    """After the time-out, up to this many times: zero all velocities (kills residual rolling) and wait 0.25 s more."""
    max_attempts_factor: int = 4
    """Give up after ``num_objects * max_attempts_factor`` drops (raises RuntimeError)."""


@dataclass(frozen=True)
class MotionConfig:
    """Arm motion: IK, collision checks and joint-space trajectories."""

    max_joint_velocity: float = 2.0
    """Peak joint speed of planned trajectories, rad/s (the Panda's limits are 2.175-2.61 rad/s)."""
    min_duration: float = 0.4
    """Shortest duration of a joint trajectory, seconds."""
    check_resolution: float = 0.04
    """Max joint-space step (rad) between collision-checked configurations along a path."""
    collision_margin: float = 0.0
    """Distance (m) below which robot and scene are considered in collision (0: touching)."""
    ik_retries: int = 16
    """Initial configurations per IK problem (the current and home configurations plus seeded random ones)."""
    view_ik_retries: int = 8
    """Restarts per candidate camera pose when checking many candidate views at once."""
    ik_iterations: int = 60
    """Maximum Gauss-Newton iterations per IK solve."""
    ik_pos_tolerance: float = 1e-3
    """IK position tolerance, metres."""
    ik_rot_tolerance: float = 1e-2
    """IK orientation tolerance, radians."""
    settle_steps: int = 24
    """Simulation steps after a trajectory ends, for the controller to converge."""
    limit_margin: float = 0.02
    """Planned grasp paths stay this far (rad) inside every joint limit, so tracking never runs into one."""
    max_path_jump: float = 0.25
    """Largest joint change (rad) allowed between neighbouring 1 cm waypoints of a straight-line path."""
    view_roll_samples: int = 4
    """Camera rolls about the optical axis tried per candidate view (evenly spaced, 0 first, then the
    smallest turns). Roll changes only how the image is rotated, not what it sees; 1 fixes the roll.
    4 (every 90 degrees) reaches nearly all that 8 does at half the extra planning time
    (``python -m benchmarks.speed.reachability``)."""


@dataclass(frozen=True)
class GraspConfig:
    """Grasp execution and outcome classification (shared by the arm and the free-floating hand)."""

    pregrasp_distance: float = 0.10
    """Back-off along the approach axis before the linear approach, metres."""
    approach_speed: float = 0.15
    """Linear approach and lift speed, m/s."""
    close_force: float = 40.0
    """Maximum force of each finger while closing and holding, N (bounded force)."""
    close_time: float = 0.6
    """Simulated seconds given to close the fingers."""
    lift_height: float = 0.15
    """Height the hand rises after closing, metres (>= 0.10)."""
    hold_time: float = 1.0
    """Simulated seconds the object must stay held after the lift."""
    success_lift: float = 0.10
    """The target must have risen at least this much (m) at the end to count as held."""
    min_width: float = 0.002
    """Finger opening (m) under which the gripper is considered closed on nothing."""
    max_width: float = 0.0805
    """Finger opening (m) above which fingers were pushed past their 8 cm limit: never a grasp."""
    workspace_z: tuple[float, float] = (-0.02, 0.6)
    """Allowed height of the grasp point above the table top, metres (else: pose off the table)."""
    try_flipped: bool = True
    """Also plan each row turned by 180 degrees about its approach axis (the same grasp for the symmetric
    Panda hand, with the wrist camera on the other side) when the row as given is infeasible."""
    grasp_ik_solutions: int = 4
    """Distinct IK solutions of the grasp pose tried (closest first) when planning its whole path."""
    approach_tolerance: float = 0.01
    """If the hand ends the approach farther than this (m) from the planned grasp pose, execution deviated
    from the plan and the trial is Invalid (never labelled Fail or Drop)."""
    lift_tolerance: float = 0.02
    """The same for the end of the lift, metres."""


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a simulated world."""

    object_set: str = "procedural"
    """``"procedural"`` (objects shipped with pybullet, works offline) or ``"ycb"``."""
    object_set_kwargs: dict = field(default_factory=dict)
    """Extra arguments for the object set (e.g. ``{"root": "/path/to/ycb"}``)."""
    gripper: str = "arm"
    """``"arm"``: the Franka Panda executes grasps; ``"free_hand"``: a free-floating Panda hand (fast labelling)."""
    time_step: float = 1.0 / 240.0
    """Physics time step, seconds."""
    solver_iterations: int = 150
    """Constraint solver iterations per step (high enough for stable grasps)."""
    gravity: float = -9.81
    """Gravity along z, m/s^2."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    table: TableConfig = field(default_factory=TableConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)

    def __post_init__(self) -> None:
        if self.gripper not in GRIPPERS:
            raise ValueError(f"gripper must be one of {GRIPPERS}, got {self.gripper!r}")
        if self.time_step <= 0 or self.solver_iterations < 1:
            raise ValueError("time_step must be > 0 and solver_iterations >= 1")
