"""``ActiveGrasp-*-v0``: one episode = one trial of the paper's protocol, as a Gymnasium environment.

reset -> the two fixed initial views; up to ``view_budget`` view actions (an index into the candidate
views); then a grasp action (a ranked, NaN-padded list of grasps), which terminates the episode.
See the README for the observation and action tables.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from .config import CameraConfig, SceneConfig, WorldConfig
from .observation import observation_space
from .protocol import ProtocolConfig, candidate_view_poses, initial_view_poses
from .scene import Scene
from .types import Outcome, RGBDView

GRASP_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw", "width")
VIEW, GRASP = 0, 1


class ActiveGraspEnv(gym.Env, EzPickle):
    """Active grasping in clutter with a Franka Panda and a wrist RGB-D camera (see module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        object_set: str = "procedural",
        num_objects: int = 10,
        num_initial_views: int = 2,
        view_budget: int = 2,
        num_candidates: int = 128,
        image_size: int | tuple[int, int] = 256,
        renderer: str = "tiny",
        max_grasps: int = 16,
        view_cost: float = 0.0,
        gripper: str = "arm",
        object_set_kwargs: dict | None = None,
        render_mode: str | None = None,
    ):
        EzPickle.__init__(
            self, object_set, num_objects, num_initial_views, view_budget, num_candidates, image_size,
            renderer, max_grasps, view_cost, gripper, object_set_kwargs, render_mode,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not 1 <= num_initial_views <= 2:
            raise ValueError(f"num_initial_views must be 1 or 2 (the protocol's fixed views), got {num_initial_views}")
        if view_budget < 0 or max_grasps < 1 or num_candidates < 1:
            raise ValueError("need view_budget >= 0, max_grasps >= 1 and num_candidates >= 1")
        w, h = (image_size, image_size) if isinstance(image_size, int) else tuple(image_size)
        self.render_mode = render_mode
        self.view_budget = int(view_budget)
        self.max_grasps = int(max_grasps)
        self.view_cost = float(view_cost)
        base = ProtocolConfig()
        self.protocol = ProtocolConfig(initial_eyes=base.initial_eyes[:num_initial_views], num_candidates=num_candidates)
        self.world_config = WorldConfig(
            object_set=object_set,
            object_set_kwargs=dict(object_set_kwargs or {}),
            gripper=gripper,
            camera=CameraConfig(width=w, height=h, renderer=renderer),
            scene=SceneConfig(num_objects=num_objects),
        )
        self._world = None  # created lazily, so constructing (and pickling) an env is cheap
        self.num_slots = num_initial_views + self.view_budget
        self.observation_space = observation_space(self.num_slots, h, w, num_candidates, self.view_budget, self.world_config.camera.far)
        grasp_low = np.array([-1.0, -1.0, -0.1, -1.0, -1.0, -1.0, -1.0, 0.0])
        grasp_high = np.array([1.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.08])
        self.action_space = spaces.OneOf(
            (
                spaces.Discrete(num_candidates),
                spaces.Box(np.tile(grasp_low, (self.max_grasps, 1)), np.tile(grasp_high, (self.max_grasps, 1)), dtype=np.float64),
            )
        )
        self._obs: dict | None = None
        self._done = True
        self._needs_reset = True
        self.timings: dict[str, float] = {}
        """Wall-clock seconds of the last reset/step phases (kept out of ``info``, which is deterministic)."""

    # -- world ------------------------------------------------------------------------------------------------
    @property
    def world(self):
        """The underlying simulated world (created on first use)."""
        if self._world is None:
            from .world import World

            self._world = World(self.world_config)
        return self._world

    # -- gymnasium API ---------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a trial: build a scene, take the initial views, offer the candidate views."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"scene", "target"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: 'scene' (Scene or path), 'target' (index or name)")
        t0 = time.perf_counter()
        world = self.world
        scene = options.get("scene")
        if scene is not None:
            scene = scene if isinstance(scene, Scene) else Scene.from_dict(scene) if isinstance(scene, dict) else Scene.load(Path(scene))
            world.load_scene(scene)
        else:
            scene = world.generate_scene(int(self.np_random.integers(2**31 - 1)))
        if "target" in options:
            scene = scene.with_target(self._target_index(scene, options["target"]))
            world.scene = scene
        t_scene = time.perf_counter()

        k = world.config.camera
        v = self.num_slots
        self._obs = {
            "rgb": np.zeros((v, k.height, k.width, 3), np.uint8),
            "depth": np.zeros((v, k.height, k.width), np.float32),
            "mask": np.zeros((v, k.height, k.width), np.uint8),
            "view_valid": np.zeros(v, np.int8),
            "camera_poses": np.zeros((v, 4, 4), np.float64),
            "intrinsics": world.camera.intrinsics.K.astype(np.float64),
            "candidate_poses": np.zeros((self.protocol.num_candidates, 4, 4), np.float64),
            "candidate_mask": np.zeros(self.protocol.num_candidates, np.int8),
            "views_taken": 0,
            "views_left": self.view_budget,
        }
        self._views: list[RGBDView] = []
        self._path_length = 0.0
        self._sim_start = world.sim_time
        initial_ok = []
        for pose in initial_view_poses(self.protocol):
            rep = world.move_camera_to(pose)
            initial_ok.append(bool(rep.ok))
            self._path_length += rep.hand_path_length
            self._add_view(world.capture())
        t_views = time.perf_counter()

        centre, centre_source = self._estimate_centroid()
        cands = candidate_view_poses(centre, self.protocol, self.np_random)
        plan = world.plan_views(cands)
        self._obs["candidate_poses"] = cands
        self._obs["candidate_mask"] = plan.reachable.astype(np.int8)
        self._candidate_q = plan.q
        self._unreachable_reasons = plan.reasons
        self._done = False
        self._needs_reset = False
        self.timings = {"scene": t_scene - t0, "initial_views": t_views - t_scene, "candidates": time.perf_counter() - t_views}
        self.timings["reset"] = time.perf_counter() - t0
        info = {
            "scene": scene.to_dict(),
            "target_name": scene.target_name,
            "target_index": scene.target,
            "initial_views_reached": initial_ok,
            "centroid_estimate": centre,
            "centroid_source": centre_source,
            "num_reachable_candidates": int(plan.reachable.sum()),
            "object_poses": {f"{i}:{n}": T for i, (n, T) in enumerate(world.object_poses())},
        }
        return self._observation(), info

    def step(self, action):
        """A view action (candidate index) or a grasp action (ranked (N, 8) grasp rows)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has terminated (a grasp was executed): call reset() to start a new one")
        kind, value = self._parse_action(action)
        if kind == VIEW:
            return self._view_step(value)
        return self._grasp_step(value)

    def render(self):
        """Third-person RGB image of the scene with the wrist camera's frustum (render_mode='rgb_array')."""
        if self.render_mode != "rgb_array":
            return None
        from .thirdperson import render_third_person

        return render_third_person(self.world, self._obs["candidate_poses"] if self._obs is not None else None)

    def close(self):
        """Release the simulator (safe to call more than once)."""
        if self._world is not None:
            self._world.close()
            self._world = None
        self._needs_reset = True

    # -- steps --------------------------------------------------------------------------------------------------
    def _view_step(self, index: int):
        t0 = time.perf_counter()
        obs = self._obs
        if obs["views_left"] <= 0:
            raise RuntimeError(f"the view budget ({self.view_budget}) is spent: the next action must be a grasp")
        obs["views_left"] -= 1
        info: dict[str, Any] = {"view_index": index}
        if not obs["candidate_mask"][index]:
            info["view_rejected"] = self._unavailable_reason(index)
        else:
            rep = self.world.move_to_configuration(self._candidate_q[index])
            obs["candidate_mask"][index] = 0  # visited (or refused): never offered again
            self._path_length += rep.hand_path_length
            if rep.ok:
                self._add_view(self.world.capture())
                info["view_taken"] = True
            else:
                self._unreachable_reasons[index] = f"motion refused: {rep.reason}"
                info["view_rejected"] = self._unreachable_reasons[index]
        info["camera_path_length"] = self._path_length
        info["sim_time"] = self.world.sim_time - self._sim_start
        self.timings = {"view_step": time.perf_counter() - t0}
        return self._observation(), -self.view_cost, False, False, info

    def _grasp_step(self, grasps: np.ndarray):
        t0 = time.perf_counter()
        res = self.world.execute_grasps(grasps)
        self._done = True
        self.timings = {"grasp_step": time.perf_counter() - t0}
        info = {
            "outcome": res.outcome.value,
            "is_success": res.outcome is Outcome.SUCCESS,
            "executed_index": -1 if res.executed_index is None else int(res.executed_index),
            "invalid_reason": res.reason if res.outcome is Outcome.INVALID else "",
            "rejections": list(res.rejections),
            "lift_height": res.lift_height,
            "views_taken": int(self._obs["views_taken"]),
            "camera_path_length": self._path_length,
            "grasp_sim_time": res.sim_time,
            "sim_time": self.world.sim_time - self._sim_start,
        }
        reward = 1.0 if res.outcome is Outcome.SUCCESS else 0.0
        return self._observation(), reward, True, False, info

    # -- helpers --------------------------------------------------------------------------------------------------
    def _add_view(self, view: RGBDView) -> None:
        obs = self._obs
        i = int(obs["views_taken"])
        obs["rgb"][i] = view.rgb
        d = view.depth.copy()
        d[~np.isfinite(d)] = 0.0  # 0 = no return, as real RGB-D sensors report it
        obs["depth"][i] = d
        obs["mask"][i] = view.target_mask
        obs["camera_poses"][i] = view.pose
        obs["view_valid"][i] = 1
        obs["views_taken"] = i + 1
        self._views.append(view)

    def _observation(self) -> dict:
        o = self._obs
        return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in o.items()}

    @property
    def views(self) -> list[RGBDView]:
        """The views taken so far in this episode."""
        return list(self._views)

    def _estimate_centroid(self) -> tuple[np.ndarray, str]:
        """Target centroid from the initial views' depth and target mask (never the simulator's truth)."""
        pts = [v.points_world(v.target_mask) for v in self._views]
        pts = np.concatenate(pts) if pts else np.zeros((0, 3))
        if len(pts) >= 20:
            return pts.mean(axis=0), "target_mask"
        return np.array(self.protocol.initial_look_at, dtype=np.float64), "region_centre (target not visible)"

    def _unavailable_reason(self, index: int) -> str:
        r = self._unreachable_reasons[index]
        return r if r else "already visited"

    def _parse_action(self, action) -> tuple[int, Any]:
        k = self.protocol.num_candidates
        if isinstance(action, tuple) and len(action) == 2:
            kind, value = action
            if int(kind) == VIEW:
                return VIEW, self._check_view_index(value)
            if int(kind) == GRASP:
                return GRASP, self._check_grasps(value)
            raise ValueError(f"action kind must be 0 (view) or 1 (grasp), got {kind!r}")
        if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
            return VIEW, self._check_view_index(action)
        if isinstance(action, np.ndarray) and action.ndim == 0 and np.issubdtype(action.dtype, np.integer):
            return VIEW, self._check_view_index(int(action))
        if isinstance(action, (np.ndarray, list)):
            return GRASP, self._check_grasps(action)
        raise ValueError(
            f"unsupported action {action!r}: use (0, view_index) with view_index in [0, {k - 1}], "
            f"or (1, grasps) with grasps an (N, 8) array [x, y, z, qx, qy, qz, qw, width]"
        )

    def _check_view_index(self, value) -> int:
        k = self.protocol.num_candidates
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            if isinstance(value, np.ndarray) and value.ndim == 0 and np.issubdtype(value.dtype, np.integer):
                value = int(value)
            else:
                raise ValueError(f"view index must be an integer in [0, {k - 1}], got {value!r} ({type(value).__name__})")
        if not 0 <= int(value) < k:
            raise ValueError(f"view index {int(value)} out of range: valid indices are [0, {k - 1}]")
        return int(value)

    def _check_grasps(self, value) -> np.ndarray:
        a = np.asarray(value, dtype=np.float64)
        if a.ndim == 1:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != 8:
            raise ValueError(f"grasps must be an (N, 8) array with columns {GRASP_COLUMNS}, got shape {a.shape}")
        return a

    @staticmethod
    def _target_index(scene: Scene, target) -> int:
        if isinstance(target, str):
            names = [o.name for o in scene.objects]
            if target not in names:
                raise ValueError(f"target {target!r} is not in the scene; objects: {names}")
            return names.index(target)
        t = int(target)
        if not 0 <= t < len(scene.objects):
            raise ValueError(f"target index {t} out of range [0, {len(scene.objects) - 1}]")
        return t
