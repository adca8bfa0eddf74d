"""``EnvConfig``: everything that defines an ``ActiveGrasp-*-v0`` env, as one validated dataclass.

``gym.make(id, **kwargs)`` and ``ActiveGraspEnv(config, **kwargs)`` merge keyword arguments into the
defaults (or into a given config) strictly: an unknown key is an error that names the allowed ones and
the closest match. Every value error names the field and its allowed values.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import GRIPPERS, RENDERERS, CameraConfig, SceneConfig, WorldConfig
from .naming import did_you_mean, unknown_keys
from .objects import OBJECT_SETS
from .protocol import ProtocolConfig

SCENE_SOURCES = ("auto", "pool", "generate")
"""Where a reset without a ``scene`` option gets its scene (see :attr:`EnvConfig.scene_source`)."""
RENDER_MODES = ("rgb_array",)
MIN_IMAGE_SIZE = 256
"""Smallest image side the camera renders (``CameraConfig``)."""
MAX_IMAGE_SIZE = 1024
"""Largest image side: an observation holds every view slot's RGB, depth and mask (4 slots at 1024 px: 32 MB)."""
MAX_OBJECTS = 30
"""Most objects per generated scene: the benchmark uses 10, the YCB set has 30, and a reset's drop-and-settle
grows with the count."""
MAX_CANDIDATES = 1024
"""Most candidate views: every reset plans the arm's IK for each of them (128 by default)."""
MAX_GRASPS = 256
"""Most rows of the grasp action."""


@dataclass(frozen=True)
class EnvConfig:
    """The settings of one env; see the module docstring for how keyword arguments merge into it."""

    object_set: str = "procedural"
    """``"procedural"`` (objects shipped with pybullet, works offline) or ``"ycb"`` (needs the YCB data)."""
    num_objects: int = 10
    """Objects per generated scene, in [1, 30] (``MAX_OBJECTS``)."""
    num_initial_views: int = 2
    """1 or 2 of the protocol's fixed initial views."""
    view_budget: int = 2
    """View actions allowed before the grasp, in [0, num_candidates] (each view visits another candidate)."""
    num_candidates: int = 128
    """Candidate views offered per episode, in [1, 1024] (``MAX_CANDIDATES``)."""
    image_size: int | tuple[int, int] = 256
    """Side (or ``(width, height)``) of the rendered images, in [256, 1024]."""
    renderer: str = "tiny"
    """``"tiny"`` (CPU, deterministic) or ``"egl"``."""
    max_grasps: int = 16
    """Rows of the grasp action (the ranked list), in [1, 256]; more rows are refused."""
    view_cost: float = 0.0
    """Reward subtracted per view step, in [0, 1]: a success is worth 1, so a negative cost would pay for looking
    and a cost above 1 would make one view outweigh a success."""
    gripper: str = "arm"
    """``"arm"``: the wrist camera rides on the arm, so the env needs it."""
    object_set_kwargs: dict = field(default_factory=dict)
    """Extra arguments of the object set (e.g. ``{"root": ycb_dir}``)."""
    render_mode: str | None = None
    """None or ``"rgb_array"`` (a third-person image)."""
    scene_source: str = "auto"
    """Where a reset without a ``scene`` option gets its scene. ``"pool"``: a scene of the shipped pool of
    pre-generated scenes (``assets/scenes/pool/<set>``), its index drawn from the env's seeded ``np_random``
    (fast: loading a scene skips the drop and settle of generating it); ``"generate"``: drop and settle a
    new scene from a seed drawn from ``np_random`` (unlimited variety); ``"auto"``: the pool when it fits
    the settings (same object set and ``num_objects``, every object available), else generation."""
    restore_after_reset: bool = False
    """End every reset with two snapshot-restore cycles (:meth:`ActiveGraspEnv.snapshot`), which clear PyBullet's
    warm-started contacts: the episode then continues bit for bit as any later restore of a snapshot taken after
    the reset does (what ``activegrasp bench table`` builds on; docs/env.md, "Snapshots"). Off by default, which
    keeps the records of the paper protocols reproducible; protocols made for the view-outcome table turn it on."""
    scene_pool: str | Path | None = None
    """Another scene pool: a directory with an ``index.json`` (as written by ``python -m benchmarks.make_scenes``)
    or a pool's index file (e.g. one of (scene, target) pairs, ``python -m benchmarks.protocol_pool``); default: the
    shipped pool of ``object_set``."""
    initial_eyes: tuple[tuple[float, float, float], ...] | None = None
    """Camera positions (world frame, metres) of the fixed initial views, one per initial view, each looking at the
    clutter region's centre; None: the paper's first ``num_initial_views`` (``ProtocolConfig.initial_eyes``, above
    the table from the robot's side). A protocol can move its initial view, e.g. low and to the side; an eye the arm
    cannot reach leaves that view as the arm's nearest pose (``info["initial_views_reached"]`` says so)."""

    def __post_init__(self) -> None:
        _choice("object_set", self.object_set, OBJECT_SETS)
        _choice("renderer", self.renderer, RENDERERS)
        _choice("scene_source", self.scene_source, SCENE_SOURCES)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {list(RENDER_MODES)}, got {self.render_mode!r}")
        if self.gripper != "arm":
            hint = " ('free_hand' has no arm to carry the wrist camera; use World(WorldConfig(gripper='free_hand')) directly)"
            raise ValueError(f"gripper must be 'arm' for the env, got {self.gripper!r}" + (hint if self.gripper in GRIPPERS else ""))
        if not isinstance(self.restore_after_reset, (bool, np.bool_)):
            raise ValueError(f"restore_after_reset must be True or False, got {self.restore_after_reset!r}")
        object.__setattr__(self, "restore_after_reset", bool(self.restore_after_reset))
        for name, low, high in (("num_objects", 1, MAX_OBJECTS), ("num_initial_views", 1, 2),
                                ("num_candidates", 1, MAX_CANDIDATES), ("max_grasps", 1, MAX_GRASPS)):
            object.__setattr__(self, name, _int_field(name, getattr(self, name), low, high))
        object.__setattr__(self, "view_budget", _int_field("view_budget", self.view_budget, 0, self.num_candidates))
        v = self.view_cost
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v) \
                or not 0.0 <= v <= 1.0:
            raise ValueError(f"view_cost must be a number in [0, 1] (a success is worth 1: a negative cost pays for "
                             f"looking, one above 1 outweighs a success), got {v!r}")
        object.__setattr__(self, "view_cost", float(v))
        if self.object_set_kwargs is None:
            object.__setattr__(self, "object_set_kwargs", {})
        if not isinstance(self.object_set_kwargs, dict):
            raise ValueError(f"object_set_kwargs must be a dict or None, got {type(self.object_set_kwargs).__name__}")
        object.__setattr__(self, "image_size", _image_size_field(self.image_size))
        if self.initial_eyes is not None:
            object.__setattr__(self, "initial_eyes", _eyes_field(self.initial_eyes, self.num_initial_views))

    # -- merging ------------------------------------------------------------------------------------------------
    @classmethod
    def merge(cls, config: "EnvConfig | dict[str, Any] | None" = None, **overrides: Any) -> "EnvConfig":
        """``config`` (or the defaults) with ``overrides`` applied; an unknown key raises, naming the allowed ones."""
        if isinstance(config, EnvConfig):
            base = dataclasses.asdict(config)
        elif config is None or isinstance(config, dict):
            base = dict(config or {})
        else:
            raise TypeError(f"config must be an EnvConfig, a dict or None, got {type(config).__name__}")
        values = {**base, **overrides}
        allowed = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in values if k not in allowed]
        if unknown:
            raise ValueError(f"unknown env option(s) {unknown_keys(unknown, allowed)}; allowed: {allowed}")
        return cls(**values)

    # -- derived configs --------------------------------------------------------------------------------------------
    @property
    def width_height(self) -> tuple[int, int]:
        """(width, height) of the rendered images."""
        return self.image_size  # type: ignore[return-value]

    def world_config(self) -> WorldConfig:
        """The simulated world these settings ask for."""
        w, h = self.width_height
        return WorldConfig(
            object_set=self.object_set,
            object_set_kwargs=dict(self.object_set_kwargs),
            gripper=self.gripper,
            camera=CameraConfig(width=w, height=h, renderer=self.renderer),
            scene=SceneConfig(num_objects=self.num_objects),
        )

    def protocol(self) -> ProtocolConfig:
        """The trial protocol: the first ``num_initial_views`` fixed views and ``num_candidates`` candidates."""
        eyes = self.initial_eyes if self.initial_eyes is not None else ProtocolConfig().initial_eyes[: self.num_initial_views]
        return ProtocolConfig(initial_eyes=eyes, num_candidates=self.num_candidates)


EYE_BOX = ((-0.2, -0.8, 0.05), (1.0, 0.8, 1.0))
"""(low, high) corners of the box an initial eye must lie in (world frame, metres): over and around the table."""


def _eyes_field(eyes, count: int) -> tuple[tuple[float, float, float], ...]:
    what = (f"initial_eyes must be {count} camera position(s) (x, y, z) in metres, one per initial view "
            f"(num_initial_views = {count})")
    try:
        arr = np.asarray(eyes, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what}, got {eyes!r}") from None
    if arr.shape != (count, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}, got {eyes!r}")
    lo, hi = (np.array(c) for c in EYE_BOX)
    bad = [tuple(e) for e in arr if np.any(e < lo) or np.any(e > hi)]
    if bad:
        raise ValueError(f"initial_eyes {bad} lie outside the box {EYE_BOX} around the table")
    return tuple(tuple(float(v) for v in e) for e in arr)


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}{did_you_mean(str(value), allowed)}")


def _int_field(name: str, value, low: int, high: int | None = None) -> int:
    """``value`` as an int in [low, high]; otherwise ValueError naming the field and its allowed values."""
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be {allowed}, got {value!r} ({type(value).__name__})")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name} must be {allowed}, got {value}")
    return int(value)


def _image_size_field(image_size) -> tuple[int, int]:
    """``image_size`` as (width, height); ValueError naming ``image_size`` and the allowed values otherwise."""
    allowed = (f"an int in [{MIN_IMAGE_SIZE}, {MAX_IMAGE_SIZE}] or a (width, height) pair of such ints (the camera's "
               "smallest resolution; the largest keeps an observation within tens of MB)")
    if isinstance(image_size, (int, np.integer)) and not isinstance(image_size, (bool, np.bool_)):
        size = (int(image_size), int(image_size))
    elif (
        isinstance(image_size, (tuple, list))
        and len(image_size) == 2
        and all(isinstance(s, (int, np.integer)) and not isinstance(s, (bool, np.bool_)) for s in image_size)
    ):
        size = (int(image_size[0]), int(image_size[1]))
    else:
        raise ValueError(f"image_size must be {allowed}, got {image_size!r}")
    if min(size) < MIN_IMAGE_SIZE or max(size) > MAX_IMAGE_SIZE:
        raise ValueError(f"image_size must be {allowed}, got {image_size!r}")
    return size
