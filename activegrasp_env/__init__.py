"""ActiveGrasp's simulated world (PyBullet): the Franka Panda, a wrist RGB-D camera, clutter scenes and grasps.

This is the only package of the project that imports pybullet. Public types live in
:mod:`activegrasp_env.types`; the world itself in :mod:`activegrasp_env.world`.
"""
from .types import CameraIntrinsics, Grasp, GraspResult, Outcome, RGBDView

__version__ = "0.1.0"
__all__ = ["CameraIntrinsics", "Grasp", "GraspResult", "Outcome", "RGBDView", "__version__"]

from gymnasium.envs.registration import register as _register

# Every episode ends by itself within view_budget + 1 steps (views, then a grasp; a view asked for with
# no view left ends it too). The TimeLimit is a safety net with room for view budgets up to 128; see
# activegrasp_env.env.MAX_EPISODE_STEPS (kept equal to this literal, so importing the package stays cheap).
_MAX_EPISODE_STEPS = 129

_register(
    id="ActiveGrasp-YCB-v0",
    entry_point="activegrasp_env.env:ActiveGraspEnv",
    kwargs={"object_set": "ycb"},
    max_episode_steps=_MAX_EPISODE_STEPS,
)
_register(
    id="ActiveGrasp-Procedural-v0",
    entry_point="activegrasp_env.env:ActiveGraspEnv",
    kwargs={"object_set": "procedural"},
    max_episode_steps=_MAX_EPISODE_STEPS,
)
