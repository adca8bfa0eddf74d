"""ActiveGrasp's simulated world (PyBullet): the Franka Panda, a wrist RGB-D camera, clutter scenes and grasps.

This is the only package of the project that imports pybullet. Public types live in
:mod:`activegrasp_env.types`; the world itself in :mod:`activegrasp_env.world`.
"""
from .types import CameraIntrinsics, Grasp, GraspResult, Outcome, RGBDView

__version__ = "0.1.0"
__all__ = ["CameraIntrinsics", "Grasp", "GraspResult", "Outcome", "RGBDView", "__version__"]

from gymnasium.envs.registration import register as _register

_register(
    id="ActiveGrasp-YCB-v0",
    entry_point="activegrasp_env.env:ActiveGraspEnv",
    kwargs={"object_set": "ycb"},
)
_register(
    id="ActiveGrasp-Procedural-v0",
    entry_point="activegrasp_env.env:ActiveGraspEnv",
    kwargs={"object_set": "procedural"},
)
