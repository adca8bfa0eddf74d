"""ActiveGrasp's simulated world (PyBullet): the Franka Panda, a wrist RGB-D camera, clutter scenes and grasps.

This is the only package of the project that imports pybullet. Public types live in
:mod:`activegrasp_env.types`; the world itself in :mod:`activegrasp_env.world`.

Policies (``policies/``) see observations only: of this package they import just the simulator-free modules of
:data:`SIMULATOR_FREE_MODULES` (``tests/test_import_rules.py`` enforces it):

=================  ==================================================================================
``types``          RGBDView, CameraIntrinsics, Grasp, GraspResult, Outcome, the grasp row's columns
``observation``    the observation space and ``views_from_observation``
``actions``        the action space and its grasp-row bounds (``GRASP_LOW``, ``GRASP_HIGH``)
``geometry``       poses and quaternions
``point_sets``     farthest-point sampling and the grasp model's input points
``threads``        torch / BLAS thread settings
``ids``            the env ids (``ENV_IDS``, ``env_id_for``)
``naming``         did-you-mean hints for errors
``files``          atomic file writes
=================  ==================================================================================
"""
from .types import CameraIntrinsics, Grasp, GraspResult, Outcome, RGBDView

__version__ = "0.1.0"
__all__ = ["CameraIntrinsics", "Grasp", "GraspResult", "Outcome", "RGBDView", "SIMULATOR_FREE_MODULES", "__version__"]
SIMULATOR_FREE_MODULES = ("types", "observation", "actions", "geometry", "point_sets", "threads", "ids", "naming", "files")
"""The modules of this package that load no simulator: the API policies may import (see the table above)."""

from gymnasium.envs.registration import register as _register

from .ids import ENV_IDS

# Every episode ends by itself within view_budget + 1 steps (views, then a grasp; a view asked for with
# no view left ends it too). The TimeLimit is a safety net with room for view budgets up to 128; see
# activegrasp_env.env.MAX_EPISODE_STEPS (kept equal to this literal, so importing the package stays cheap).
_MAX_EPISODE_STEPS = 129

for _set, _id in ENV_IDS.items():  # ActiveGrasp-YCB-v0, ActiveGrasp-Procedural-v0
    _register(id=_id, entry_point="activegrasp_env.env:ActiveGraspEnv", kwargs={"object_set": _set},
              max_episode_steps=_MAX_EPISODE_STEPS)
