"""The paper's trial protocol in geometry: the fixed initial views and the candidate-view sphere."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import fibonacci_sphere, look_at


@dataclass(frozen=True)
class ProtocolConfig:
    """Initial views and candidate views of one trial."""

    initial_eyes: tuple[tuple[float, float, float], ...] = ((0.25, -0.25, 0.45), (0.25, 0.25, 0.45))
    """Camera positions of the fixed initial views (world frame, metres): above the table, from the robot side."""
    initial_look_at: tuple[float, float, float] = (0.5, 0.0, 0.03)
    """The point the initial views look at (the centre of the clutter region)."""
    num_candidates: int = 128
    """Candidate views per trial (spherical Fibonacci sampling)."""
    radius_range: tuple[float, float] = (0.3, 0.5)
    """Candidate camera distances from the target centroid, metres (uniform)."""
    min_elevation_deg: float = 10.0
    """Candidates lie on the part of the sphere at least this far above the centroid's horizontal plane."""

    def __post_init__(self) -> None:
        if self.num_candidates < 1:
            raise ValueError(f"num_candidates must be >= 1, got {self.num_candidates}")
        lo, hi = self.radius_range
        if not 0 < lo <= hi:
            raise ValueError(f"radius_range must satisfy 0 < min <= max, got {self.radius_range}")
        if not -90.0 <= self.min_elevation_deg < 90.0:
            raise ValueError(f"min_elevation_deg must be in [-90, 90), got {self.min_elevation_deg}")


def initial_view_poses(cfg: ProtocolConfig) -> np.ndarray:
    """(V0, 4, 4) world-from-camera poses of the fixed initial views."""
    return np.stack([look_at(np.array(e), np.array(cfg.initial_look_at)) for e in cfg.initial_eyes])


def candidate_view_poses(centre: np.ndarray, cfg: ProtocolConfig, rng: np.random.Generator) -> np.ndarray:
    """(K, 4, 4) camera poses on a spherical Fibonacci lattice around ``centre``, looking at it.

    The lattice covers the spherical cap above ``min_elevation_deg`` evenly (points are generated
    on the cap directly, not filtered), and each view's radius is drawn uniformly from
    ``radius_range`` with ``rng``.
    """
    centre = np.asarray(centre, dtype=np.float64)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise ValueError(f"centre must be a finite 3-vector, got {centre}")
    k = cfg.num_candidates
    # Fibonacci lattice on the cap z >= sin(min_elevation): uniform in z over [z0, 1] is uniform in area.
    z0 = np.sin(np.radians(cfg.min_elevation_deg))
    unit = fibonacci_sphere(k)
    z = z0 + (1.0 - z0) * (unit[:, 2] + 1.0) / 2.0
    r_xy = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    phi = np.arctan2(unit[:, 1], unit[:, 0])
    dirs = np.stack([r_xy * np.cos(phi), r_xy * np.sin(phi), z], axis=1)
    radii = rng.uniform(cfg.radius_range[0], cfg.radius_range[1], size=k)
    return np.stack([look_at(centre + r * d, centre) for r, d in zip(radii, dirs)])
