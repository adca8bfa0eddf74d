"""The episode's Gaussian map, shared by the map-based selectors (FisherRF, ActiveGrasp).

:class:`MapSelector` keeps one :class:`~policies.perception.gaussian_map.train.GaussianMapper` per episode
(``reset`` starts a new one) and, before each decision, adds the views of the observation it has not seen yet
(an observation whose views do not extend the seen ones starts a new map: a new episode without ``reset``).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from activegrasp_env.observation import views_from_observation
from activegrasp_env.types import CameraIntrinsics, RGBDView

from ..perception.gaussian_map.config import MapConfig
from ..perception.gaussian_map.train import GaussianMapper
from .base import ViewSelector


def intrinsics_from_observation(observation: dict) -> CameraIntrinsics:
    """The camera intrinsics of an observation (K and the image size of its ``depth`` stack)."""
    K = np.asarray(observation["intrinsics"], dtype=np.float64)
    h, w = np.asarray(observation["depth"]).shape[1:3]
    return CameraIntrinsics(int(w), int(h), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))


def unseen_views(observation: dict, seen_poses: list[np.ndarray]) -> tuple[list[RGBDView], bool]:
    """(views not seen yet, restart): the views beyond the first ``len(seen_poses)``; ``restart`` when the
    observation's views do not extend the seen ones (a new episode without ``reset``): then all its views."""
    views = views_from_observation(observation)
    n = len(seen_poses)
    restart = len(views) < n or any(not np.allclose(v.pose, p) for v, p in zip(views, seen_poses))
    return (views if restart else views[n:]), restart


class MapSelector(ViewSelector):
    """A view selector that scores candidates on the episode's Gaussian map (subclasses implement ``score``)."""

    def __init__(self, map_config: MapConfig) -> None:
        super().__init__()
        self.map_config = map_config
        self._seed = map_config.train.seed
        self.mapper = self._new_mapper()  # also loads the compiled kernels (never inside a decision)
        self._seen: list[np.ndarray] = []

    def _new_mapper(self) -> GaussianMapper:
        cfg = self.map_config
        if self._seed != cfg.train.seed:
            cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=self._seed))
        return GaussianMapper(cfg)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode with an empty map (``seed``, if given, seeds the map's training)."""
        super().reset(seed)
        if seed is not None:
            self._seed = int(seed)
        self.mapper = self._new_mapper()
        self._seen = []

    def update(self, observation: dict) -> int:
        """Add the observation's views the map has not seen yet; returns how many were added."""
        views, restart = unseen_views(observation, self._seen)
        if restart:
            self.mapper = self._new_mapper()
            self._seen = []
        for v in views:
            self.mapper.add_view(v)
            self._seen.append(np.array(v.pose, dtype=np.float64))
        return len(views)
