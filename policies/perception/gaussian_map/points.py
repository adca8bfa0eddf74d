"""Foreground / background point sets for the grasp model, drawn from the Gaussian map.

The returned points index into the map's ``means`` tensor, so gradients flow from the points back to
the means: ``GraspPoints.foreground == gmap.means[GraspPoints.foreground_index]``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import torch

from activegrasp_env import point_sets

from .config import PointsConfig
from .gaussians import GaussianMap


@dataclass
class GraspPoints:
    """Point sets for the grasp model, with indices back into the map."""

    foreground: torch.Tensor
    """(P, 3) target points (differentiable w.r.t. the map's means)."""
    background: torch.Tensor
    """(Q, 3) surrounding background points (differentiable w.r.t. the map's means); Q = P unless none exist."""
    foreground_index: torch.Tensor
    """(P,) long: row of each foreground point in ``gmap.means``."""
    background_index: torch.Tensor
    """(Q,) long: row of each background point in ``gmap.means``."""
    centre: torch.Tensor
    """(3,) centre (mean) of the kept foreground cluster (detached)."""
    messages: list[str] = field(default_factory=list)
    """Human-readable notes about every fallback taken, with their figures (the warning names their kinds only)."""
    coverage: float = 1.0
    """Fraction of the foreground Gaussians (target probability and opacity above the thresholds) that lie in
    the selected cluster."""
    eps: float = 0.0
    """The DBSCAN eps used (metres; the density-aware value unless ``PointsConfig.dbscan_eps`` is set)."""
    unique_foreground: int = 0
    """Distinct Gaussians among the foreground points (< ``num_points`` means the FPS order was repeated)."""
    unique_background: int = 0
    """Distinct Gaussians among the background points."""


def farthest_point_sampling(points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices (long tensor) of ``k`` points by farthest point sampling: the shared rule of
    :func:`activegrasp_env.point_sets.farthest_point_sampling` (start nearest the centroid, first maximum)."""
    return torch.as_tensor(point_sets.farthest_point_sampling(points.detach().double().numpy(), k), dtype=torch.long)


def _fps_exact(idx: torch.Tensor, means: torch.Tensor, k: int, what: str, notes: list[tuple[str, str]]) -> torch.Tensor:
    """``k`` indices by FPS; with fewer than ``k`` distinct Gaussians, all of them in FPS order, repeated cyclically
    (so every Gaussian appears floor(k/n) or ceil(k/n) times and the extra copies are spread over the set)."""
    order = idx[farthest_point_sampling(means[idx], k)]
    if len(order) < k:
        notes.append((f"{what} FPS order repeated cyclically",
                      f"only {len(order)} {what} Gaussians (< {k}); the FPS order is repeated cyclically to fill {k} points"))
        order = order[torch.arange(k) % len(order)]
    return order


def has_foreground(gmap: GaussianMap, cfg: PointsConfig = PointsConfig()) -> bool:
    """Whether the map holds a Gaussian :func:`grasp_points` counts as the target's (else it raises)."""
    with torch.no_grad():
        solid = torch.sigmoid(gmap.opacity_logits.detach()) > cfg.min_opacity
        return bool((solid & (torch.sigmoid(gmap.semantic_logits.detach()) > cfg.semantic_threshold)).any())


def grasp_points(gmap: GaussianMap, cfg: PointsConfig = PointsConfig()) -> GraspPoints:
    """Foreground (largest DBSCAN cluster of target Gaussians) and nearby background points, FPS to ``num_points``."""
    from sklearn.cluster import DBSCAN  # local import: keeps `import policies.perception.gaussian_map` light

    notes: list[tuple[str, str]] = []  # (kind, message with its figures)
    with torch.no_grad():
        sp = torch.sigmoid(gmap.semantic_logits.detach())
        op = torch.sigmoid(gmap.opacity_logits.detach())
        mu = gmap.means.detach()
        solid = op > cfg.min_opacity
        fg = torch.nonzero(solid & (sp > cfg.semantic_threshold)).squeeze(1)
        if len(fg) == 0:
            raise ValueError(
                f"no foreground Gaussians (target probability > {cfg.semantic_threshold} and opacity > "
                f"{cfg.min_opacity}) in a map of {len(gmap)}: is the target visible in any view?"
            )
        pts = mu[fg].double().numpy()
        n_fg = len(fg)
        eps = cfg.dbscan_eps if cfg.dbscan_eps is not None else density_eps(pts, cfg)
        keep, best = None, None
        min_samples = cfg.dbscan_min_samples
        while keep is None and min_samples >= 3:
            labels = DBSCAN(eps=eps, min_samples=min_samples).fit(pts).labels_
            if (labels >= 0).any():
                counts = np.bincount(labels[labels >= 0])
                cand = np.nonzero(labels == int(np.argmax(counts)))[0]  # ties: lowest label
                if best is None or len(cand) > len(best):
                    best = cand
                if len(cand) >= cfg.min_cluster_fraction * len(fg):
                    keep = cand
                    break
                what = f"its largest cluster holds only {len(cand)} of {len(fg)} foreground Gaussians"
            else:
                what = f"it found no cluster among {len(fg)} foreground Gaussians"
            nxt = min_samples // 2
            notes.append(("DBSCAN relaxed",
                f"DBSCAN(eps={eps:.4f}, min_samples={min_samples}): {what} (map too sparse for these "
                f"settings); retrying with min_samples={nxt}" if nxt >= 3 else
                f"DBSCAN(eps={eps:.4f}, min_samples={min_samples}): {what}; giving up relaxing"))
            min_samples = nxt
        if keep is None and best is not None:
            keep = best
            notes.append(("DBSCAN: the largest cluster kept",
                          f"keeping the largest DBSCAN cluster found ({len(best)} of {len(fg)} foreground Gaussians)"))
        if keep is None:
            notes.append(("DBSCAN: no cluster", f"no DBSCAN cluster at all; using all {len(fg)} foreground Gaussians"))
            keep = np.arange(len(fg))
        fg = fg[torch.as_tensor(keep, dtype=torch.long)]
        centre = mu[fg].mean(0)
        bg_all = torch.nonzero(solid & (sp <= cfg.semantic_threshold)).squeeze(1)
        d = (mu[bg_all] - centre).norm(dim=1)
        bg = bg_all[d <= cfg.background_radius]
        if len(bg) == 0 and len(bg_all) > 0:
            near = torch.argsort(d, stable=True)[: cfg.num_points]
            notes.append(("no background nearby",
                f"no background Gaussian within {cfg.background_radius} m of the target centre; "
                f"using the {len(near)} nearest ones instead"))
            bg = bg_all[near]
        fg_idx = _fps_exact(fg, mu, cfg.num_points, "foreground", notes)
        if len(bg) > 0:
            bg_idx = _fps_exact(bg, mu, cfg.num_points, "background", notes)
        else:
            notes.append(("no background", "the map has no background Gaussians; the background set is empty"))
            bg_idx = torch.zeros(0, dtype=torch.long)
    if notes:
        # One warning per call, its text the kinds only: Python shows each text once per place, so a benchmark's
        # log gets one line per kind, not one per decision; the figures are in GraspPoints.messages.
        kinds = "; ".join(dict.fromkeys(k for k, _ in notes))
        warnings.warn(f"grasp_points on a sparse map: {kinds} (GraspPoints.messages has the figures)", stacklevel=2)
    return GraspPoints(
        foreground=gmap.means.index_select(0, fg_idx),
        background=gmap.means.index_select(0, bg_idx),
        foreground_index=fg_idx,
        background_index=bg_idx,
        centre=centre,
        messages=[m for _, m in notes],
        coverage=len(fg) / n_fg,
        eps=float(eps),
        unique_foreground=int(torch.unique(fg_idx).numel()),
        unique_background=int(torch.unique(bg_idx).numel()),
    )


def density_eps(points: np.ndarray, cfg: PointsConfig = PointsConfig()) -> float:
    """Density-aware DBSCAN eps: ``dbscan_eps_factor`` x the median distance of the points to their
    ``dbscan_min_samples``-th nearest neighbour, clipped to [``dbscan_eps_min``, ``dbscan_eps_max``]."""
    from sklearn.neighbors import NearestNeighbors

    n = len(points)
    k = min(cfg.dbscan_min_samples, n - 1)
    if k < 1:
        return cfg.dbscan_eps_max
    # DBSCAN counts the point itself among its min_samples neighbours: the k-th other point is column k
    d = NearestNeighbors(n_neighbors=k + 1).fit(points).kneighbors(points)[0][:, k]
    return float(np.clip(cfg.dbscan_eps_factor * np.median(d), cfg.dbscan_eps_min, cfg.dbscan_eps_max))
