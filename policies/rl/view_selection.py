"""``ViewSelectionEnv``: the ActiveGrasp env as a discrete view-selection problem for stable-baselines3.

The RL agent only decides *where to look next* (or to stop looking); the grasp itself comes from a
pluggable, observation-only grasp policy (default: :class:`policies.grasping.antipodal.AntipodalGraspPolicy`).

Actions: ``Discrete(K + 1)``; ``0 .. K-1`` = move to candidate view ``a``, ``K`` = "grasp now" (the grasp
policy is run on every view taken so far and its ranked grasps are executed; the episode terminates).
:meth:`ViewSelectionEnv.action_masks` gives the valid actions for sb3-contrib's ``MaskablePPO``.

Observation (a flat ``Dict`` that SB3's ``MultiInputPolicy`` accepts), with ``V`` view slots
(initial views + view budget), ``K`` candidates and ``S`` the image side:

=======================  ============================  ======================================================
key                      space                         content
=======================  ============================  ======================================================
``image``                Box(0, 255, (S, S, C*V) u8)   per view slot, in slot order, the channels listed in
                                                       ``channels`` (default rgb(3), depth(1), mask(1): C = 5),
                                                       area-averaged from the env's resolution to S x S.
                                                       depth: 0 = no return / empty slot, else
                                                       1 + round(254 * (d - lo) / (hi - lo)), d clipped to
                                                       ``depth_range``; mask: 255 * target-pixel fraction.
                                                       Unused slots are all zero.
``candidate_positions``  Box(-2, 2, (K*3,) f32)        candidate camera positions minus the env observation's
                                                       ``candidate_centre`` (the estimated target centroid),
                                                       metres, row-major (x0 y0 z0 x1 ...)
``candidate_mask``       Box(0, 1, (K,) f32)           1 = the candidate is reachable and not yet visited
``view_positions``       Box(-2, 2, (V*3,) f32)        positions of the views taken (same frame), 0 if unused
``view_valid``           Box(0, 1, (V,) f32)           1 = the slot holds a view
``views_left``           Discrete(B + 1)               views left in the budget (SB3 one-hot encodes it)
=======================  ============================  ======================================================
"""
from __future__ import annotations

import time
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from activegrasp_env.ids import env_id_for
from activegrasp_env.observation import views_from_observation

from ..grasping.base import GraspPolicy

CHANNELS = {"rgb": 3, "depth": 1, "mask": 1}
POSITION_BOUND = 2.0


def _area_matrix(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) weights of exact area averaging (output pixel i covers [i, i+1) * n_in / n_out)."""
    edges = np.arange(n_out + 1) * (n_in / n_out)
    lo, hi = edges[:-1, None], edges[1:, None]
    px = np.arange(n_in)[None, :]
    overlap = np.clip(np.minimum(hi, px + 1) - np.maximum(lo, px), 0.0, None)
    return overlap / overlap.sum(axis=1, keepdims=True)


def area_downsample(img: np.ndarray, size: int, _cache: dict = {}) -> np.ndarray:  # noqa: B006 (cache)
    """Area-average an (H, W) or (H, W, C) array to (size, size[, C]) float64 (any H, W >= 1)."""
    h, w = img.shape[:2]
    a = np.asarray(img, dtype=np.float64)
    if h % size == 0 and w % size == 0:  # integer factors: a plain block mean (fast path)
        fh, fw = h // size, w // size
        return a.reshape(size, fh, size, fw, *a.shape[2:]).mean(axis=(1, 3))
    key = (h, w, size)
    if key not in _cache:
        _cache[key] = (_area_matrix(h, size), _area_matrix(w, size))
    mh, mw = _cache[key]
    rows = (mh @ a.reshape(h, -1)).reshape(size, w, *a.shape[2:])  # (S, W, ...)
    return np.moveaxis(np.tensordot(mw, rows, axes=([1], [1])), 0, 1)  # (S, S, ...)


def observation_space(num_candidates: int, num_slots: int, view_budget: int, image_size: int,
                      channels: Sequence[str]) -> spaces.Dict:
    """The wrapper's observation space (see the module docstring); also what a saved agent is rebuilt with."""
    k, v, s = int(num_candidates), int(num_slots), int(image_size)
    c = sum(CHANNELS[name] for name in channels) * v
    return spaces.Dict(
        {
            "image": spaces.Box(0, 255, (s, s, c), np.uint8),
            "candidate_positions": spaces.Box(-POSITION_BOUND, POSITION_BOUND, (k * 3,), np.float32),
            "candidate_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
            "view_positions": spaces.Box(-POSITION_BOUND, POSITION_BOUND, (v * 3,), np.float32),
            "view_valid": spaces.Box(0.0, 1.0, (v,), np.float32),
            "views_left": spaces.Discrete(int(view_budget) + 1),
        }
    )


SLOT_KEYS = ("rgb", "depth", "mask", "view_valid", "camera_poses")
"""The env observation's per-view-slot arrays (first axis: the slot)."""


def pad_view_slots(raw: dict, num_slots: int) -> dict:
    """An env observation with fewer view slots than ``num_slots`` extended by empty slots at the end (all zero,
    ``view_valid`` 0: what an unused slot holds anyway), e.g. a protocol with 1 initial + 1 chosen view for an
    agent trained with 2 + 2. The other entries are shared, not copied. ValueError if it has more slots."""
    have = len(raw["view_valid"])
    if have > num_slots:
        raise ValueError(f"the observation has {have} view slots, more than the {num_slots} to pad to")
    if have == num_slots:
        return raw
    out = dict(raw)
    for k in SLOT_KEYS:
        a = np.asarray(raw[k])
        out[k] = np.concatenate([a, np.zeros((num_slots - have, *a.shape[1:]), a.dtype)])
    return out


class ObservationEncoder:
    """Raw env observations -> the wrapper's observations (one episode at a time; views are only appended, so
    each new slot is encoded once). Shared by :class:`ViewSelectionEnv` and the RL view selector
    (:mod:`policies.views.rl`), so an agent sees the same numbers in training and in the benchmark."""

    def __init__(self, num_slots: int, image_size: int = 64, channels: Sequence[str] = ("rgb", "depth", "mask"),
                 depth_range: tuple[float, float] = (0.1, 1.2)):
        if isinstance(image_size, bool) or not isinstance(image_size, (int, np.integer)) or not 1 <= image_size <= 1024:
            raise ValueError(f"image_size must be an integer in [1, 1024] (the side of the agent's image), got {image_size!r}")
        if isinstance(channels, str):
            raise ValueError(f"channels must be a sequence of names from {tuple(CHANNELS)}, e.g. ('rgb', 'depth'), "
                             f"got the string {channels!r}")
        channels = tuple(channels)
        if not channels or any(c not in CHANNELS for c in channels) or len(set(channels)) != len(channels):
            raise ValueError(f"channels must be distinct names from {tuple(CHANNELS)}, got {channels}")
        try:
            lo, hi = (float(v) for v in depth_range)
        except (TypeError, ValueError):
            raise ValueError(f"depth_range must be a (lo, hi) pair of numbers in metres, got {depth_range!r}") from None
        if not 0.0 <= lo < hi < float("inf"):
            raise ValueError(f"depth_range must satisfy 0 <= lo < hi, got {depth_range}")
        self.num_slots, self.image_size, self.channels, self.depth_range = int(num_slots), int(image_size), channels, (lo, hi)
        self.per_slot = sum(CHANNELS[n] for n in channels)
        self._image = np.zeros((self.image_size, self.image_size, self.per_slot * self.num_slots), np.uint8)
        self._slots_encoded = 0
        self.centroid = np.zeros(3)

    def reset(self, centroid: np.ndarray) -> None:
        """Start an episode whose candidates are centred on ``centroid`` (the env observation's ``candidate_centre``)."""
        self.centroid = np.array(centroid, dtype=np.float64)
        self._image[:] = 0
        self._slots_encoded = 0

    def encode_slot(self, raw: dict, i: int) -> np.ndarray:
        """(S, S, per_slot) uint8 planes of view slot ``i``."""
        planes = []
        for name in self.channels:
            if name == "rgb":
                planes.append(np.clip(np.rint(area_downsample(raw["rgb"][i], self.image_size)), 0, 255))
            elif name == "mask":
                planes.append(np.rint(255.0 * area_downsample(raw["mask"][i].astype(bool), self.image_size))[..., None])
            else:
                d = np.asarray(raw["depth"][i], dtype=np.float64)
                valid = (d > 0) & np.isfinite(d)
                frac = area_downsample(valid, self.image_size)
                total = area_downsample(np.where(valid, d, 0.0), self.image_size)
                mean = np.divide(total, frac, out=np.zeros_like(total), where=frac > 0)
                lo, hi = self.depth_range
                q = 1.0 + np.rint(254.0 * (np.clip(mean, lo, hi) - lo) / (hi - lo))
                planes.append(np.where(frac >= 0.5, q, 0.0)[..., None])
        return np.concatenate(planes, axis=-1).astype(np.uint8)

    def encode(self, raw: dict) -> dict:
        """The wrapper observation of a raw env observation of the current episode."""
        valid = np.asarray(raw["view_valid"], dtype=bool)
        if len(valid) != self.num_slots:
            raise ValueError(f"the observation has {len(valid)} view slots, this encoder {self.num_slots} "
                             "(num_initial_views + view_budget must match the ones it was built for)")
        per = self.per_slot
        for i in range(self._slots_encoded, self.num_slots):  # views only ever get appended: encode new slots once
            if not valid[i]:
                break
            self._image[..., i * per : (i + 1) * per] = self.encode_slot(raw, i)
            self._slots_encoded = i + 1
        c = self.centroid
        cand = np.asarray(raw["candidate_poses"])[:, :3, 3] - c
        views = np.where(valid[:, None], np.asarray(raw["camera_poses"])[:, :3, 3] - c, 0.0)
        b = POSITION_BOUND
        return {
            "image": self._image.copy(),
            "candidate_positions": np.clip(cand, -b, b).astype(np.float32).ravel(),
            "candidate_mask": np.asarray(raw["candidate_mask"], dtype=np.float32),
            "view_positions": np.clip(views, -b, b).astype(np.float32).ravel(),
            "view_valid": valid.astype(np.float32),
            "views_left": int(raw["views_left"]),
        }


def _default_grasp_policy() -> GraspPolicy:
    from policies.grasping.antipodal import AntipodalGraspPolicy  # lazy: scipy etc. only when needed

    return AntipodalGraspPolicy()


def generate_scenes(env: gym.Env, n: int, seed: int = 0) -> list[dict]:
    """``n`` scenes (as scene dicts, to pass as ``scenes=``) that the env builds for seeds ``seed, seed + 1, ...``.

    Only the env's public API is used: each seeded reset reports its scene in ``info["scene"]``.
    """
    return [env.reset(seed=int(seed) + i)[1]["scene"] for i in range(int(n))]


class ViewSelectionEnv(gym.Env):
    """Discrete next-best-view selection on top of an ActiveGrasp env (see the module docstring).

    An env of its own (not a ``gym.Wrapper``): ``unwrapped`` is this env, with its ``Discrete`` action space,
    so checkers that look at ``env.unwrapped`` (SB3's ``check_env``) see the problem the agent solves. The
    ActiveGrasp env it drives is ``base_env`` (closed with it).

    Parameters
    ----------
    env:
        An ``ActiveGraspEnv`` (bare or from ``gym.make``).
    grasp_policy:
        ``policy(views, max_grasps, seed) -> (max_grasps, 8)`` NaN-padded ranked grasps. Default:
        ``AntipodalGraspPolicy()`` (imported lazily).
    image_size:
        Side S of the square ``image`` observation (area-averaged from the env's images).
    channels:
        Which per-slot planes the image stacks, in order: any of ``"rgb"``, ``"depth"``, ``"mask"``.
    depth_range:
        (lo, hi) metres mapped to depth levels 1..255 (0 means no return).
    scenes:
        Optional fixed scenes (anything the env's ``reset(options={"scene": ...})`` takes: ``Scene``, scene
        dicts, or JSON paths) cycled through on reset, in an order shuffled per pass by the reset seed,
        instead of a new scene per episode.
    strict_masks:
        If True, a masked action raises ValueError. If False (default, what ``check_env`` and unmasked
        algorithms need) a masked action is still executed as the env defines it: a view of an unreachable
        or visited candidate spends a view and is rejected by the env (``info["view_rejected"]``); a view
        action when the budget is spent grasps instead. Either way ``info["masked_action"]`` is True.
    record_actions:
        If True, every action the wrapper receives is appended to ``action_log`` as
        ``(action, was_allowed_by_mask)``.
    early_grasp:
        If True (default) "grasp now" is allowed at every step; if False the mask allows it only once the
        view budget is spent (or no candidate is left), so an agent always takes the full budget, as the
        benchmark's protocols and every hand-made selector do (``activegrasp train rl`` trains that way).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        env: gym.Env,
        grasp_policy: GraspPolicy | None = None,
        image_size: int = 64,
        channels: Sequence[str] = ("rgb", "depth", "mask"),
        depth_range: tuple[float, float] = (0.1, 1.2),
        scenes: Sequence[Any] | None = None,
        strict_masks: bool = False,
        record_actions: bool = False,
        early_grasp: bool = True,
    ):
        super().__init__()
        self.env = env
        self.base_env = env
        """The ActiveGrasp env the view choices are played in (as given: bare or from ``gym.make``)."""
        base = env.unwrapped
        for attr in ("protocol", "view_budget", "max_grasps", "num_slots"):
            if not hasattr(base, attr):
                raise TypeError(f"ViewSelectionEnv wraps an ActiveGraspEnv; {type(base).__name__} has no {attr!r}")
        self.encoder = ObservationEncoder(int(base.num_slots), image_size, channels, depth_range)
        self.grasp_policy = grasp_policy if grasp_policy is not None else _default_grasp_policy()
        if not callable(self.grasp_policy):
            raise TypeError("grasp_policy must be callable: policy(views, max_grasps, seed) -> (max_grasps, 8)")
        self.image_size = self.encoder.image_size
        self.channels = self.encoder.channels
        self.depth_range = self.encoder.depth_range
        self.scenes = list(scenes) if scenes is not None else None
        if self.scenes is not None and not self.scenes:
            raise ValueError("scenes must not be empty (pass None to generate a scene per episode)")
        self.strict_masks = bool(strict_masks)
        self.record_actions = bool(record_actions)
        self.early_grasp = bool(early_grasp)
        self.action_log: list[tuple[int, bool]] = []

        self.num_candidates = int(base.protocol.num_candidates)
        self.grasp_action = self.num_candidates
        self.view_budget = int(base.view_budget)
        self.max_grasps = int(base.max_grasps)
        self.num_slots = int(base.num_slots)
        self.action_space = spaces.Discrete(self.num_candidates + 1)
        self.observation_space = observation_space(self.num_candidates, self.num_slots, self.view_budget,
                                                   self.image_size, self.channels)
        self._raw: dict | None = None
        self._done = True
        self._scene_rng = np.random.default_rng()
        self._policy_rng = np.random.default_rng()
        self._scene_order: list[int] = []
        self._policy_seed: int | None = None
        self.timings: dict[str, float] = {}
        """Wall-clock seconds of the last step's phases (kept out of ``info``, which stays deterministic)."""

    @property
    def render_mode(self):
        return self.env.render_mode

    def render(self):
        """The ActiveGrasp env's render (a third-person image with ``render_mode="rgb_array"``)."""
        return self.env.render()

    def close(self):
        """Close the ActiveGrasp env (safe to call more than once)."""
        self.env.close()
        self._done = True

    # -- gymnasium API ---------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the wrapped env (on the next fixed scene if ``scenes`` was given) and encode the observation."""
        self._done = True  # until this reset has succeeded: a failed one leaves no episode to step in
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}")
        super().reset(seed=seed)
        options = dict(options or {})
        if seed is not None:  # the wrapper's own streams (the wrapped env is reseeded with the same seed)
            self._scene_rng = np.random.default_rng([int(seed), 0])
            self._policy_rng = np.random.default_rng([int(seed), 1])
            self._scene_order = []
        if self.scenes is not None and "scene" not in options:
            if not self._scene_order:
                self._scene_order = [int(i) for i in self._scene_rng.permutation(len(self.scenes))]
            options["scene"] = self.scenes[self._scene_order.pop(0)]
        raw, info = self.env.reset(seed=seed, options=options or None)
        self._policy_seed = int(self._policy_rng.integers(2**31 - 1))
        self.encoder.reset(raw["candidate_centre"])
        self._done = False
        return self._encode(raw), info

    def step(self, action):
        """A view action (0..K-1) or "grasp now" (K)."""
        if self._done:
            raise RuntimeError("no episode to step in (not reset yet, terminated, or the last reset failed): call "
                               "reset() before step()")
        a = self._check_action(action)
        mask = self.action_masks()
        allowed = bool(mask[a])
        if self.record_actions:
            self.action_log.append((a, allowed))
        if not allowed and self.strict_masks:
            raise ValueError(f"action {a} is masked ({self._why_masked(a)}); allowed actions: {np.flatnonzero(mask).tolist()}")
        t0 = time.perf_counter()
        if a == self.grasp_action or self._raw["views_left"] <= 0:
            views = self._views()
            grasps = np.asarray(self.grasp_policy(views, self.max_grasps, self._policy_seed), dtype=np.float64)
            if grasps.ndim != 2 or grasps.shape[1] != 8:
                raise ValueError(f"grasp policy returned shape {grasps.shape}, expected (max_grasps, 8)")
            t1 = time.perf_counter()
            raw, reward, terminated, truncated, info = self.env.step((1, grasps[: self.max_grasps]))
            self.timings = {"grasp_policy": t1 - t0, "grasp_step": time.perf_counter() - t1}
            info = dict(info, num_grasps_given=int(np.isfinite(grasps[:, 0]).sum()))
        else:
            raw, reward, terminated, truncated, info = self.env.step((0, a))
            self.timings = {"view_step": time.perf_counter() - t0}
        self._done = bool(terminated or truncated)
        info = dict(info, action=a, masked_action=not allowed)
        return self._encode(raw), float(reward), bool(terminated), bool(truncated), info

    # -- masks ---------------------------------------------------------------------------------------------------
    def action_masks(self) -> np.ndarray:
        """(K + 1,) bool: candidate views that are reachable and unvisited while budget is left; grasp always."""
        m = np.zeros(self.num_candidates + 1, dtype=bool)
        m[self.grasp_action] = True
        if self._raw is not None and not self._done and self._raw["views_left"] > 0:
            m[: self.num_candidates] = np.asarray(self._raw["candidate_mask"], dtype=bool)
            if not self.early_grasp and m[: self.num_candidates].any():
                m[self.grasp_action] = False
        return m

    def _why_masked(self, a: int) -> str:
        if a == self.grasp_action:
            return "early_grasp=False: the grasp action waits until the view budget is spent"
        if self._raw["views_left"] <= 0:
            return f"the view budget ({self.view_budget}) is spent: only the grasp action {self.grasp_action} is allowed"
        return f"candidate {a} is unreachable or already visited"

    def _check_action(self, action) -> int:
        k1 = self.num_candidates + 1
        a = action
        if isinstance(a, np.ndarray) and a.size == 1 and np.issubdtype(a.dtype, np.integer):
            a = a.reshape(()).item()
        if isinstance(a, (bool, np.bool_)) or not isinstance(a, (int, np.integer)):
            raise ValueError(
                f"action must be an integer in [0, {k1 - 1}] (0..{k1 - 2} = candidate view, {k1 - 1} = grasp now), "
                f"got {action!r} ({type(action).__name__})"
            )
        if not 0 <= int(a) < k1:
            raise ValueError(f"action {int(a)} out of range: valid actions are [0, {k1 - 1}] ({k1 - 1} = grasp now)")
        return int(a)

    # -- observation ----------------------------------------------------------------------------------------------
    def _views(self):
        """The views of the last observation, as the grasp policy takes them (observations only)."""
        return views_from_observation(self._raw)

    def _encode(self, raw: dict) -> dict:
        self._raw = raw
        return self.encoder.encode(raw)


WRAPPER_KEYS = ("grasp_policy", "image_size", "channels", "depth_range", "scenes", "strict_masks", "record_actions",
                "early_grasp")
"""Keyword arguments of :func:`make_view_selection_env` that go to the wrapper (the rest go to the env)."""


def make_view_selection_env(object_set: str = "procedural", **kwargs) -> ViewSelectionEnv:
    """``ViewSelectionEnv(gym.make("ActiveGrasp-<YCB|Procedural>-v0", **env_kwargs), **wrapper_kwargs)``: the
    entry point of the ``ActiveGrasp-ViewSelection-*-v0`` ids. ``grasp_policy`` may be a name of
    :mod:`policies.grasping.registry` (``"antipodal"``, ``"ebm"``) or a policy; keys in :data:`WRAPPER_KEYS`
    go to the wrapper, every other key to the env (``view_budget``, ``num_objects``, ``image_size`` of the
    wrapper vs ``env_image_size``... see below).

    The env's own ``image_size`` is passed as ``env_image_size`` (``image_size`` is the wrapper's S)."""
    wrapper = {k: kwargs.pop(k) for k in WRAPPER_KEYS if k in kwargs}
    if "env_image_size" in kwargs:
        kwargs["image_size"] = kwargs.pop("env_image_size")
    if isinstance(wrapper.get("grasp_policy"), str):
        from policies.grasping.registry import make_grasp_policy

        wrapper["grasp_policy"] = make_grasp_policy(wrapper["grasp_policy"])
    env = gym.make(f"activegrasp_env:{env_id_for(object_set)}", **kwargs)  # gymnasium imports the package (registers the ids)
    try:
        return ViewSelectionEnv(env, **wrapper)
    except Exception:
        env.close()
        raise
