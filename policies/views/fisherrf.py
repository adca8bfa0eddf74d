"""FisherRF next-best view (Jiang et al., ECCV 2024) on the episode's Gaussian map.

The selector keeps one :class:`~policies.perception.gaussian_map.train.GaussianMapper` per episode
(``reset`` starts a new one), adds to it every view of the observation it has not seen yet, and scores each
available candidate x by the expected information gain of the FisherRF paper with a diagonal Laplace
approximation,

    score(x) = sum_j H_x,j / (H_D,j + lambda),

j running over every scalar map parameter except rotation (the map has none: means, log scales, opacity logits,
SH colour, semantic logits), H_x = diag(J_x^T J_x) the exact Fisher of the RGB image rendered at the candidate
(96 px wide), H_D the same summed over the taken views (128 px), lambda = 1e-6: the map's
``FisherConfig.fisherrf()`` preset, computed by the compiled (numba) kernels. As everywhere in the map, the
Gaussians no taken view constrains are left out of the sum (``docs/gaussian_map.md``). ``region="target"``
restricts the sum to the Gaussians of the target (see :class:`FisherRFConfig.target_threshold`).

Observation-only: it reads the views, intrinsics and candidate poses of the observation, nothing else.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..perception.gaussian_map.config import FisherConfig, MapConfig
from ..perception.gaussian_map.fisher import candidate_fisher, information_gain, training_precision
from .base import available
from .episode_map import MapSelector, intrinsics_from_observation

REGIONS = ("map", "target")


@dataclass(frozen=True)
class FisherRFConfig:
    """Settings of :class:`FisherRFSelector` (the defaults are the FisherRF paper's choices)."""

    map: MapConfig = field(default_factory=MapConfig)
    """The Gaussian map (training, rendering backend: the compiled numba kernels by default)."""
    fisher: FisherConfig = field(default_factory=FisherConfig.fisherrf)
    """Channels, parameters, prior and resolutions of the Fisher: the FisherRF preset (RGB only, every parameter,
    lambda = 1e-6; candidates at 96 px, H_D at 128 px)."""
    region: str = "map"
    """``"map"``: sum over the whole map (FisherRF); ``"target"``: only over the target's Gaussians."""
    target_threshold: float = 0.5
    """With ``region="target"``: a Gaussian belongs to the target's region when its semantic (target) probability
    is above this (the same rule as the grasp model's foreground points). When the map has no such Gaussian the
    whole map is used (``last_region`` says so)."""

    def __post_init__(self) -> None:
        if self.region not in REGIONS:
            raise ValueError(f"region must be one of {list(REGIONS)}, got {self.region!r}")
        if not 0.0 <= self.target_threshold < 1.0:
            raise ValueError(f"target_threshold must be in [0, 1), got {self.target_threshold}")


class FisherRFSelector(MapSelector):
    """FisherRF: the candidate whose RGB image carries the most Fisher information relative to the taken views."""

    name = "fisherrf"

    def __init__(self, config: FisherRFConfig | None = None, **overrides):
        """``FisherRFSelector()``, ``FisherRFSelector(region="target")`` or ``FisherRFSelector(FisherRFConfig(...))``;
        keyword arguments override fields of the config."""
        base = config if config is not None else FisherRFConfig()
        self.config = dataclasses.replace(base, **overrides) if overrides else base
        super().__init__(self.config.map)
        self.last_region = self.config.region
        """The region the last score summed over (``"map (no target Gaussians)"`` when a target region was asked
        for but the map had none)."""

    def region_weights(self) -> torch.Tensor | None:
        """(N,) 0/1 weights of the Gaussians in the scored region (None: the whole map)."""
        self.last_region = self.config.region
        if self.config.region == "map":
            return None
        w = (self.mapper.map.semantic_probs.detach() > self.config.target_threshold).to(self.mapper.map.dtype)
        if not bool(w.any()):
            self.last_region = "map (no target Gaussians)"
            return None
        return w

    def score(self, observation: dict) -> np.ndarray:
        """Information gain of every available candidate (NaN where masked); fills ``last_timings``."""
        mask = available(observation)
        t0 = time.perf_counter()
        self.update(observation)
        t1 = time.perf_counter()
        scores = np.full(mask.shape, np.nan)
        gmap = self.mapper.map
        if len(gmap) == 0 or not self.mapper.taken_views:  # nothing observed (no finite depth anywhere)
            scores[mask] = 0.0
            self.last_timings = {"map_update": t1 - t0, "fisher": 0.0, "gain": 0.0}
            return scores
        k = intrinsics_from_observation(observation)
        poses = np.asarray(observation["candidate_poses"], dtype=np.float64)[mask]
        cfg, rcfg = self.config.fisher, self.config.map.render
        with torch.no_grad():
            F = candidate_fisher(gmap, poses, k, cfg, rcfg)
            H = training_precision(gmap, self.mapper.taken_views, cfg, rcfg)
            t2 = time.perf_counter()
            gain = information_gain(F, H, self.region_weights())
        scores[mask] = gain.double().numpy()
        t3 = time.perf_counter()
        self.last_timings = {"map_update": t1 - t0, "fisher": t2 - t1, "gain": t3 - t2}
        return scores
