"""``ActiveGrasp-*-v0``: one episode = one trial of the paper's protocol, as a Gymnasium environment.

reset -> the two fixed initial views; up to ``view_budget`` view actions (an index into the candidate
views); then a grasp action (a ranked, NaN-padded list of grasps), which terminates the episode. A view
action once the budget is spent also terminates it, as Invalid (reward 0): every action inside
``action_space`` is legal, so an episode lasts at most ``view_budget + 1`` steps.
See docs/env.md (and :mod:`activegrasp_env.observation`) for the observation and action tables and the ``info`` keys.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from .actions import GRASP, VIEW, action_space, as_integer, parse_action
from .env_config import EnvConfig
from .observation import observation_space, workspace_bounds
from .protocol import candidate_view_poses, initial_view_poses
from .scene import Scene, ScenePool, shipped_pool_dir
from .types import Outcome, RGBDView

RESET_OPTIONS = ("scene", "target")
MAX_EPISODE_STEPS = 129
"""``max_episode_steps`` of the registered ids: room for a view budget of up to 128 (the default number of
candidates) plus the grasp. The env ends every episode by itself within ``view_budget + 1`` steps, so the
TimeLimit wrapper never cuts a protocol episode short unless ``view_budget > 128`` (then pass
``max_episode_steps=view_budget + 1`` to ``gym.make``)."""
BUDGET_SPENT_REASON = "view requested after the view budget was spent"
"""``outcome_reason`` of an episode ended by a view action when no view was left."""
OUTCOME_DEFINITIONS = {
    Outcome.SUCCESS: "target lifted and held by both fingers",
    Outcome.DROP: "the gripper touched the target but did not hold it",
    Outcome.FAIL: "the gripper never touched the target",
    Outcome.INVALID: "no grasp was executed",
}
"""``outcome_reason`` when the grasp executor gives no reason of its own: the outcome's definition."""


@dataclass(frozen=True)
class EnvSnapshot:
    """An episode's state between two steps (:meth:`ActiveGraspEnv.snapshot`): the simulation, the observation,
    the views and the episode's bookkeeping. Valid until the env's next reset; held in memory only."""

    world: Any
    """The world's :class:`~activegrasp_env.snapshots.WorldState`."""
    observation: dict
    views: tuple
    path_length: float
    sim_start: float
    unreachable_reasons: tuple
    done: bool


class ActiveGraspEnv(gym.Env, EzPickle):
    """Active grasping in clutter with a Franka Panda and a wrist RGB-D camera (see module docstring).

    Settings: an :class:`~activegrasp_env.env_config.EnvConfig` (every field documented there), given as
    ``config`` and/or as keyword arguments merged into it strictly (``gym.make`` kwargs arrive this way):
    ``ActiveGraspEnv(view_budget=3)``, ``ActiveGraspEnv(EnvConfig(object_set="ycb"), view_budget=3)``. An
    unknown key is an error naming the allowed ones; every value error names the field and its allowed values.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, config: EnvConfig | dict | None = None, **kwargs: Any):
        cfg = EnvConfig.merge(config, **kwargs)
        EzPickle.__init__(self, cfg)
        self.config = cfg
        """The env's settings (an :class:`~activegrasp_env.env_config.EnvConfig`)."""
        w, h = cfg.width_height
        self.render_mode = cfg.render_mode
        self.view_budget = cfg.view_budget
        self.max_grasps = cfg.max_grasps
        self.view_cost = cfg.view_cost
        self.protocol = cfg.protocol()
        self.world_config = cfg.world_config()
        num_candidates = cfg.num_candidates
        scene_source, scene_pool = cfg.scene_source, cfg.scene_pool
        self.scene_source = scene_source
        self.scene_pool: ScenePool | None = self._open_pool(scene_source, scene_pool)
        """The scene pool seeded resets draw from (None: scenes are generated)."""
        self._pool_checked = False
        self._world = None  # created lazily, so constructing (and pickling) an env is cheap
        self.num_slots = cfg.num_initial_views + self.view_budget
        self.workspace = workspace_bounds(self.world_config.table, self.world_config.grasp)
        """(low, high) corners of the box the target centroid estimate (``candidate_centre``) is clipped to (table
        x/y, grasp z range)."""
        self.observation_space = observation_space(
            self.num_slots, h, w, num_candidates, self.view_budget, self.world_config.camera.far,
            workspace=self.workspace, candidate_radius=self.protocol.radius_range[1],
        )
        self.action_space = action_space(num_candidates, self.max_grasps)
        """``OneOf((Discrete(K), GraspRows(max_grasps)))``: see :mod:`activegrasp_env.actions`."""
        self._obs: dict | None = None
        self._done = True
        self._needs_reset = True
        self.timings: dict[str, float] = {}
        """Wall-clock seconds of the last reset/step phases (kept out of ``info``, which is deterministic)."""

    def _open_pool(self, scene_source: str, scene_pool) -> ScenePool | None:
        """The pool for ``scene_source`` ("pool": must fit; "auto": if it fits; "generate": none)."""
        given = scene_pool is not None  # a pool the user named must be usable: only the shipped one may be absent
        if scene_source == "generate":
            if given:
                raise ValueError(f"scene_pool={str(scene_pool)!r} is given but scene_source='generate' never uses it; "
                                 "use scene_source='pool' (or 'auto'), or leave scene_pool out")
            return None
        root = Path(scene_pool) if given else shipped_pool_dir(self.world_config.object_set)
        try:
            pool = ScenePool.load(root)
        except (FileNotFoundError, ValueError) as e:
            if scene_source == "pool" or given:
                raise ValueError(f"scene_source={scene_source!r}: the scene pool {str(root)!r} cannot be used: {e}") from e
            return None
        n = self.world_config.scene.num_objects
        why = ""
        if pool.object_set != self.world_config.object_set:
            why = f"its scenes use object set {pool.object_set!r}, the env {self.world_config.object_set!r}"
        elif pool.num_objects is not None and pool.num_objects != n:
            why = f"its scenes have num_objects={pool.num_objects}, the env asks for {n} (use scene_source='generate')"
        if why:
            if scene_source == "pool" or given:
                raise ValueError(f"scene_source={scene_source!r}: the scene pool {str(root)!r} does not fit the env: {why}")
            return None
        return pool

    # -- world ------------------------------------------------------------------------------------------------
    @property
    def world(self):
        """The underlying simulated world (created on first use)."""
        if self._world is None:
            from .world import World

            self._world = World(self.world_config)
        return self._world

    def _usable_pool(self) -> ScenePool | None:
        """The scene pool, once checked against the world's object set (every object name must exist)."""
        if self.scene_pool is not None and not self._pool_checked:
            missing = sorted(self.scene_pool.object_names - set(self.world.objects.names()))
            if missing:
                if self.scene_source == "pool" or self.config.scene_pool is not None:
                    raise ValueError(f"scene_source='pool' but the object set lacks objects the pool uses: {missing[:5]}"
                                     + (" ..." if len(missing) > 5 else ""))
                self.scene_pool = None  # "auto": fall back to generating scenes
            self._pool_checked = True
        return self.scene_pool

    # -- gymnasium API ---------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a trial: build a scene, take the initial views, offer the candidate views.

        The options are checked before anything moves; if the reset raises anyway (a scene that cannot be
        loaded, a target name a generated scene lacks), the env refuses to step until a reset succeeds.
        """
        self._needs_reset = True  # until this reset has finished: a failed reset leaves no episode to step in
        self._done = True
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}; allowed keys: "
                             f"{list(RESET_OPTIONS)}")
        options = dict(options or {})
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(map(str, unknown))}; allowed: 'scene' (Scene, scene "
                             "dict or path of a scene JSON file), 'target' (object index or name)")
        scene = self._scene_option(options["scene"]) if options.get("scene") is not None else None
        if "scene" in options and options["scene"] is None:
            raise ValueError("reset option 'scene' is None: pass a Scene, a scene dict or a path, or leave it out")
        target = self._target_option(options["target"], scene) if "target" in options else None
        super().reset(seed=seed)
        t0 = time.perf_counter()
        world = self.world
        pool_index = -1
        if scene is not None:
            world.load_scene(scene)
            source = "option"
        elif self._usable_pool() is not None:
            pool_index = int(self.np_random.integers(len(self.scene_pool)))
            scene = self.scene_pool.scene(pool_index)
            if target is not None:
                self._target_option(target, scene)  # before loading: a name the pool's scene lacks moves nothing
            world.load_scene(scene)
            source = "pool"
        else:
            scene = world.generate_scene(int(self.np_random.integers(2**31 - 1)))
            source = "generate"
        if target is not None:
            scene = scene.with_target(self._target_option(target, scene))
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
            "candidate_centre": np.zeros(3, np.float64),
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
            rep = world.move_camera_to(pose, nearest_roll=True)  # roll free: the shortest motion
            initial_ok.append(bool(rep.ok))
            self._path_length += rep.hand_path_length
            self._add_view(world.capture())
        t_views = time.perf_counter()

        centre, centre_source = self._estimate_centroid()
        self._obs["candidate_centre"] = np.array(centre, dtype=np.float64)  # where every candidate looks
        cands = candidate_view_poses(centre, self.protocol, self.np_random)
        plan = world.plan_views(cands)
        # Offer the poses the planned configurations reach: the candidates turned about their optical axis by
        # the camera roll the planner chose (what a view sees is the same; the image is rotated).
        self._obs["candidate_poses"] = cands if plan.poses is None else np.asarray(plan.poses, dtype=np.float64).reshape(cands.shape)
        self._obs["candidate_mask"] = plan.reachable.astype(np.int8)
        self._candidate_q = plan.q
        self._unreachable_reasons = plan.reasons
        self._done = False
        self._needs_reset = False
        if self.config.restore_after_reset:  # a canonical start: as every restore of a snapshot taken now
            for _ in range(2):  # twice: the contact cache a first restore leaves still carries the steps before it
                self.world.restore_state(self.world.save_state())
        self.timings = {"scene": t_scene - t0, "initial_views": t_views - t_scene, "candidates": time.perf_counter() - t_views}
        self.timings["reset"] = time.perf_counter() - t0
        info = {
            "scene": scene.to_dict(),
            "scene_source": source,
            "scene_pool_index": pool_index,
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
            raise RuntimeError("no episode to step in (not reset yet, closed, or the last reset failed): call reset() before step()")
        if self._done:
            raise RuntimeError(
                "the episode has terminated (a grasp was executed, or a view was asked for with no view left): "
                "call reset() to start a new one"
            )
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

    # -- snapshots ----------------------------------------------------------------------------------------------
    def snapshot(self) -> EnvSnapshot:
        """The episode's state now, to come back to with :meth:`restore` (e.g. every candidate view from the
        state after the initial views, without a new reset).

        On one host, every continuation from a restore of one snapshot is bitwise the same as every other. The
        continuation that did not go through a restore is not: PyBullet warm-starts its contact solver from the
        contacts of the last steps, which a restore clears, and the ~1e-6 m that makes can change a grasp's
        outcome. To have the first continuation match the later ones, take and restore a snapshot twice before it
        (``restore_after_reset`` does this in every reset; docs/env.md, "Snapshots").
        Call these on ``env.unwrapped``: wrappers such as ``TimeLimit`` keep step counts a restore does not
        rewind."""
        if self._needs_reset:
            raise RuntimeError("no episode to snapshot (not reset yet, closed, or the last reset failed): call reset() first")
        return EnvSnapshot(self.world.save_state(), self._observation(), tuple(self._views), self._path_length,
                           self._sim_start, tuple(self._unreachable_reasons), self._done)

    def restore(self, snap: EnvSnapshot) -> dict:
        """Return the episode to a :meth:`snapshot` taken since the last reset; returns its observation."""
        if not isinstance(snap, EnvSnapshot):
            raise TypeError(f"restore() takes an EnvSnapshot from env.snapshot(), got {type(snap).__name__}")
        if self._needs_reset:
            raise RuntimeError("no episode to restore into (not reset yet, closed, or the last reset failed)")
        try:
            self.world.restore_state(snap.world)
        except ValueError as e:
            raise ValueError(f"this snapshot belongs to an earlier episode: {e}") from None
        self._obs = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in snap.observation.items()}
        self._views = list(snap.views)
        self._path_length = snap.path_length
        self._sim_start = snap.sim_start
        self._unreachable_reasons = list(snap.unreachable_reasons)
        self._done = snap.done
        return self._observation()

    # -- steps --------------------------------------------------------------------------------------------------
    def _view_step(self, index: int):
        t0 = time.perf_counter()
        obs = self._obs
        if obs["views_left"] <= 0:
            # Legal in the action space, so not an error: the trial ends without a grasp (Invalid, reward 0).
            self._done = True
            info = self._end_info(Outcome.INVALID, BUDGET_SPENT_REASON)
            info["view_index"] = index
            self.timings = {"view_step": time.perf_counter() - t0}
            return self._observation(), 0.0, True, False, info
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
        res = self.world.execute_grasp_rows(grasps)  # checked by parse_action: trusted
        self._done = True
        self.timings = {"grasp_step": time.perf_counter() - t0}
        info = self._end_info(res.outcome, res.reason or OUTCOME_DEFINITIONS[res.outcome], res)
        reward = 1.0 if res.outcome is Outcome.SUCCESS else 0.0
        return self._observation(), reward, True, False, info

    def _end_info(self, outcome: Outcome, reason: str, res=None) -> dict[str, Any]:
        """The ``info`` of the step that ends an episode (a grasp, or a view once the budget is spent)."""
        return {
            "outcome": outcome.value,
            "is_success": outcome is Outcome.SUCCESS,
            "outcome_reason": reason,
            "invalid_reason": reason if outcome is Outcome.INVALID else "",
            "executed_index": -1 if res is None or res.executed_index is None else int(res.executed_index),
            "rejections": [] if res is None else list(res.rejections),
            "lift_height": 0.0 if res is None else res.lift_height,
            "views_taken": int(self._obs["views_taken"]),
            "camera_path_length": self._path_length,
            "grasp_sim_time": 0.0 if res is None else res.sim_time,
            "sim_time": self.world.sim_time - self._sim_start,
        }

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
            centre = pts.mean(axis=0)
            lo, hi = self.workspace
            clipped = np.clip(centre, lo, hi)  # keeps candidate_centre and the candidates inside their bounds
            if np.array_equal(clipped, centre):
                return centre, "target_mask"
            return clipped, "target_mask (clipped to the workspace)"
        return np.array(self.protocol.initial_look_at, dtype=np.float64), "region_centre (target not visible)"

    def _unavailable_reason(self, index: int) -> str:
        r = self._unreachable_reasons[index]
        return r if r else "already visited"

    def _parse_action(self, action) -> tuple[int, Any]:
        return parse_action(action, self.protocol.num_candidates, self.max_grasps)

    def _scene_option(self, scene) -> Scene:
        """The ``scene`` reset option as a Scene of this env's object set, or a ValueError naming what it was."""
        if isinstance(scene, Scene):
            out = scene
        elif isinstance(scene, (dict, str, Path)):
            if isinstance(scene, (str, Path)) and not Path(scene).is_file():
                raise ValueError(f"reset option 'scene': no scene file {str(scene)!r}")
            try:
                out = Scene.from_dict(scene) if isinstance(scene, dict) else Scene.load(Path(scene))
            except ValueError as e:
                raise ValueError(f"reset option 'scene': {e}") from None
        else:
            raise ValueError(f"reset option 'scene' must be a Scene, a scene dict or the path of a scene JSON file, "
                             f"got {type(scene).__name__}")
        if out.object_set != self.world_config.object_set:
            raise ValueError(f"reset option 'scene' uses object set {out.object_set!r}, the env "
                             f"{self.world_config.object_set!r}")
        return out

    def _target_option(self, target, scene: Scene | None):
        """The ``target`` option checked as far as ``scene`` allows (None: not known yet, a generated scene
        of ``num_objects`` objects): an index is returned as an int, a name as itself."""
        n = len(scene.objects) if scene is not None else self.config.num_objects
        if isinstance(target, str):
            if scene is not None:
                return self._target_index(scene, target)
            return target
        t = as_integer(target, f"reset option 'target' (an object index in [0, {n - 1}] or an object name)")
        if not 0 <= t < n:
            raise ValueError(f"reset option 'target': index {t} out of range [0, {n - 1}]")
        return t

    @staticmethod
    def _target_index(scene: Scene, target) -> int:
        if isinstance(target, str):
            names = [o.name for o in scene.objects]
            if target not in names:
                raise ValueError(f"reset option 'target': {target!r} is not in the scene; objects: {names}")
            return names.index(target)
        t = as_integer(target, "reset option 'target'")
        if not 0 <= t < len(scene.objects):
            raise ValueError(f"reset option 'target': index {t} out of range [0, {len(scene.objects) - 1}]")
        return t
