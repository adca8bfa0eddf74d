"""Breyer et al. (IROS 2022), "Closed-loop next-best-view planning for target-driven grasping": the view gain.

A TSDF of the views taken so far (:mod:`policies.perception.tsdf`: a 0.3 m cube of 40^3 voxels, centred on the
target's estimated centre, truncation 4 voxels) and, per candidate view:

1. the target's bounding box (the axis-aligned box of the target-mask points of all views taken, grown by
   ``box_margin``) is projected into the candidate's image; rays are cast through every ``downsample``-th
   pixel of that rectangle: origin = camera position ``t``, direction ``R K^-1 [u + 0.5, v + 0.5, 1]``
   (normalised) with ``[R | t]`` the candidate's world-from-camera pose. (A reference implementation
   applies the camera-from-world transform here, i.e. the inverse pose; :func:`pixel_rays` is tested
   against a camera looking at a known point.)
2. each ray is marched from where it enters the TSDF cube to where it leaves the target box, in steps of half a
   voxel; it stops at the first surface crossing: an observed sample with TSDF <= 0 right after an observed
   sample > 0 (a surface seen from the front; entering the negative band from unobserved space is not a
   crossing: that is the band seen from behind).
3. the voxels inside the target box that the rays pass before stopping and whose TSDF is in (-1, 0) (behind an
   observed surface, within the truncation band: space a view has seen *from the back only*) are collected; the
   score is the number of distinct such voxels over all rays of the candidate (with ``count_unobserved=True``,
   unobserved voxels in the box count as well).

A view that looks at the target's hidden side therefore scores the voxels just behind the surfaces seen so far,
while a view from the side already seen stops at the seen surface and scores ~0. The paper's utility also
subtracts a motion cost; here the score is the gain alone (the benchmark's protocol has no motion budget).
Everything is vectorised in numpy over all candidates, rays and steps. Observation-only.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from activegrasp_env.types import RGBDView

from ..perception.tsdf import TSDFConfig, TSDFVolume
from .base import ViewSelector, available
from .episode_map import unseen_views


@dataclass(frozen=True)
class BreyerConfig:
    """Settings of :class:`BreyerSelector`; the defaults follow Breyer et al.'s code where it has one."""

    tsdf: TSDFConfig = field(default_factory=TSDFConfig)
    """The TSDF: 0.3 m cube, 40^3 voxels (7.5 mm), truncation 4 voxels (3 cm)."""
    downsample: int = 8
    """Rays through every this-many-th pixel (in u and v) of the target box's image rectangle, at the
    observation's resolution (256 px: a 32 x 32 grid over the whole image)."""
    step_voxels: float = 0.5
    """Ray-marching step, in voxels."""
    box_margin: float = 0.02
    """The target box is the axis-aligned box of the observed target points grown by this on every side (metres):
    the points cover only the seen surfaces, and the band behind them (up to the 3 cm truncation) must be inside
    the box to be counted."""
    count_unobserved: bool = False
    """Also count the unobserved voxels inside the box (off: the paper counts TSDF in (-1, 0) only)."""
    min_target_points: int = 20
    """Fewer target points than this in the views taken: the cube is centred on the observation's
    ``candidate_centre`` (where every candidate looks: the env's target estimate) and the box is ``fallback_box``
    wide."""
    fallback_box: float = 0.1
    """Edge of the target box used when the target has not been seen (metres)."""
    max_samples: int = 2_000_000
    """Rays are marched in chunks of at most about this many samples (memory bound)."""

    def __post_init__(self) -> None:
        if self.downsample < 1 or not self.step_voxels > 0 or self.box_margin < 0 or not self.fallback_box > 0:
            raise ValueError(f"need downsample >= 1, step_voxels > 0, box_margin >= 0, fallback_box > 0; got {self}")


def pixel_rays(pose: np.ndarray, K: np.ndarray, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rays through the centres of pixels (u, v) of a camera at ``pose`` (world-from-camera, OpenCV).

    Returns ``(origin (3,), directions (M, 3) unit)``: origin = the camera position ``pose[:3, 3]``, direction
    ``R K^-1 [u + 0.5, v + 0.5, 1]`` normalised, ``R = pose[:3, :3]``.
    """
    T = np.asarray(pose, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    dc = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(u)], 1)
    d = dc @ T[:3, :3].T
    return T[:3, 3].copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


def _box_rays(pose: np.ndarray, K: np.ndarray, width: int, height: int, lo: np.ndarray, hi: np.ndarray,
              downsample: int) -> tuple[np.ndarray, np.ndarray]:
    """Rays through every ``downsample``-th pixel of the image rectangle the box [lo, hi] projects to."""
    T = np.asarray(pose, dtype=np.float64)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pc = (corners - T[:3, 3]) @ T[:3, :3]
    if np.all(pc[:, 2] <= 1e-6):
        return T[:3, 3].copy(), np.zeros((0, 3))  # box behind the camera
    if np.any(pc[:, 2] <= 1e-6):  # the camera is inside / beside the box: the whole image
        u0, u1, v0, v1 = 0, width - 1, 0, height - 1
    else:
        u = K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]
        v = K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]
        u0, u1 = max(int(np.floor(u.min())), 0), min(int(np.floor(u.max())), width - 1)
        v0, v1 = max(int(np.floor(v.min())), 0), min(int(np.floor(v.max())), height - 1)
        if u0 > u1 or v0 > v1:
            return T[:3, 3].copy(), np.zeros((0, 3))  # outside the image
    uu, vv = np.meshgrid(np.arange(u0, u1 + 1, downsample), np.arange(v0, v1 + 1, downsample), indexing="xy")
    return pixel_rays(T, K, uu, vv)


def _slab(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit ray parameters of rays o + t d (rows) through the box [lo, hi] (t_in > t_out: a miss)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        a, b = (lo - o) * inv, (hi - o) * inv
    return np.minimum(a, b).max(1), np.maximum(a, b).min(1)


def breyer_gain(tsdf: TSDFVolume, box_lo, box_hi, poses: np.ndarray, K: np.ndarray, width: int, height: int,
                config: BreyerConfig = BreyerConfig(), timings: dict | None = None) -> np.ndarray:
    """(V,) Breyer et al.'s gain of each camera pose (see the module docstring): distinct voxels inside the box
    [box_lo, box_hi] with TSDF in (-1, 0) (and unobserved ones with ``count_unobserved``) that the rays through
    the box's image rectangle pass before their first surface crossing. ``timings``, if given, receives the
    seconds of "raycast" (rays, marching, crossings) and "gain" (the distinct-voxel count)."""
    tic = time.perf_counter()
    if timings is not None:
        timings.update(raycast=0.0, gain=0.0)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    K = np.asarray(K, dtype=np.float64)
    n = tsdf.resolution
    vs = tsdf.voxel_size
    lo = np.maximum(np.asarray(box_lo, dtype=np.float64), tsdf.origin)
    hi = np.minimum(np.asarray(box_hi, dtype=np.float64), tsdf.upper)
    out = np.zeros(len(poses), dtype=np.int64)
    if np.any(lo >= hi):
        return out
    # the voxels whose centres lie in the box, and what counts
    c = (np.arange(n) + 0.5) * vs
    inb = [((tsdf.origin[a] + c) >= lo[a]) & ((tsdf.origin[a] + c) <= hi[a]) for a in range(3)]
    in_box = (inb[0][:, None, None] & inb[1][None, :, None] & inb[2][None, None, :]).reshape(-1)
    vals = tsdf.values().reshape(-1).astype(np.float64)  # NaN = unobserved
    observed = ~np.isnan(vals)
    behind = observed & (vals > -1.0) & (vals < 0.0)
    countable = in_box & (behind | (~observed if config.count_unobserved else False))
    # rays of every candidate
    origins, dirs, owner = [], [], []
    for i, T in enumerate(poses):
        o, d = _box_rays(T, K, width, height, lo, hi, config.downsample)
        origins.append(np.broadcast_to(o, d.shape))
        dirs.append(d)
        owner.append(np.full(len(d), i))
    O, D, who = np.concatenate(origins), np.concatenate(dirs), np.concatenate(owner)
    if len(D) == 0:
        return out
    c_in, c_out = _slab(O, D, tsdf.origin, tsdf.upper)
    b_in, b_out = _slab(O, D, lo, hi)
    t0 = np.maximum(c_in, 0.0)
    t1 = np.minimum(b_out, c_out)
    hit = (b_in <= b_out) & (b_out > 0) & (t1 > t0)
    O, D, who, t0, t1 = O[hit], D[hit], who[hit], t0[hit], t1[hit]
    step = config.step_voxels * vs
    nsteps = np.ceil((t1 - t0) / step).astype(np.int64)
    keys = []
    start = 0
    while start < len(D):  # chunks of rays, each at most ~max_samples samples
        smax = max(int(nsteps[start]), 1)
        stop = start + 1
        while stop < len(D) and (stop - start + 1) * max(smax, int(nsteps[stop])) <= config.max_samples:
            smax = max(smax, int(nsteps[stop]))
            stop += 1
        keys.append(_march(O[start:stop], D[start:stop], who[start:stop], t0[start:stop], t1[start:stop], smax,
                           step, tsdf, vals, observed, countable))
        start = stop
    tac = time.perf_counter()
    k = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
    out += np.bincount(k // (n**3), minlength=len(poses))
    if timings is not None:
        timings.update(raycast=tac - tic, gain=time.perf_counter() - tac)
    return out


def _march(O, D, who, t0, t1, S, step, tsdf, vals, observed, countable) -> np.ndarray:
    """Keys ``owner * n^3 + voxel`` of the countable voxels the rays pass before their first surface crossing."""
    n = tsdf.resolution
    s = np.arange(S)
    t = t0[:, None] + (s[None, :] + 0.5) * step  # (R, S)
    inside = t < t1[:, None]
    p = O[:, None, :] + t[..., None] * D[:, None, :]
    idx = np.clip(np.floor((p - tsdf.origin) / tsdf.voxel_size).astype(np.int64), 0, n - 1)
    flat = (idx[..., 0] * n + idx[..., 1]) * n + idx[..., 2]
    obs = observed[flat] & inside
    v = np.where(obs, vals[flat], np.nan)
    # a surface seen from the front: an observed sample <= 0 right after an observed sample > 0 (an unobserved gap
    # in between means the negative band is entered from space no view has seen, i.e. from behind)
    with np.errstate(invalid="ignore"):
        crossing = np.zeros(v.shape, bool)
        crossing[:, 1:] = (v[:, 1:] <= 0.0) & (v[:, :-1] > 0.0)
    first = np.where(crossing.any(1), crossing.argmax(1), S)
    count = inside & (s[None, :] < first[:, None]) & countable[flat]
    return who[:, None].repeat(S, 1)[count] * (n**3) + flat[count]


class BreyerSelector(ViewSelector):
    """Breyer et al.'s next-best view: the candidate whose rays see the most voxels behind the target's seen surfaces."""

    name = "breyer"

    def __init__(self, config: BreyerConfig | None = None, **overrides):
        """``BreyerSelector()``, ``BreyerSelector(downsample=4)`` or ``BreyerSelector(BreyerConfig(...))``."""
        super().__init__()
        base = config if config is not None else BreyerConfig()
        self.config = dataclasses.replace(base, **overrides) if overrides else base
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: forget the TSDF and the target box."""
        super().reset(seed)
        self.tsdf: TSDFVolume | None = None
        self._pending: list[RGBDView] = []
        self._seen: list[np.ndarray] = []
        self._pts_lo = np.full(3, np.inf)
        self._pts_hi = np.full(3, -np.inf)
        self._pts_sum = np.zeros(3)
        self._num_target_points = 0
        self.last_info: dict = {}
        """Of the last score: ``centre`` (the cube's), ``centre_source``, ``box`` ((2, 3) lo / hi of the target box)."""

    def update(self, observation: dict) -> int:
        """Fuse the observation's unseen views into the TSDF (the cube is placed at the first call); returns how many."""
        views, restart = unseen_views(observation, self._seen)
        if restart:
            self.reset()
        for v in views:
            pts = v.points_world(v.target_mask)
            if len(pts):
                self._pts_lo = np.minimum(self._pts_lo, pts.min(0))
                self._pts_hi = np.maximum(self._pts_hi, pts.max(0))
                self._pts_sum += pts.sum(0)
                self._num_target_points += len(pts)
            self._seen.append(np.array(v.pose, dtype=np.float64))
        if self.tsdf is None:  # first call of the episode: place the cube (views = every view so far)
            if self._num_target_points >= self.config.min_target_points:
                centre, src = self._pts_sum / self._num_target_points, "target points"
            else:
                centre, src = np.array(observation["candidate_centre"], dtype=np.float64), "candidate centre"
            self.tsdf = TSDFVolume.centred(centre, self.config.tsdf)
            self.last_info = {"centre": centre, "centre_source": src}
        for v in views:
            self.tsdf.integrate_view(v)
        return len(views)

    def target_box(self) -> np.ndarray:
        """(2, 3) lo / hi of the target box (observed target points' AABB + margin; a fallback box if unseen)."""
        if self._num_target_points >= self.config.min_target_points:
            m = self.config.box_margin
            return np.stack([self._pts_lo - m, self._pts_hi + m])
        c = self.last_info.get("centre", self.tsdf.origin + self.tsdf.config.size / 2)
        h = self.config.fallback_box / 2
        return np.stack([c - h, c + h])

    def score(self, observation: dict) -> np.ndarray:
        """Gain of every available candidate (NaN where masked); fills ``last_timings`` and ``last_info``."""
        mask = available(observation)
        t0 = time.perf_counter()
        self.update(observation)
        t1 = time.perf_counter()
        box = self.target_box()
        K = np.asarray(observation["intrinsics"], dtype=np.float64)
        h, w = np.asarray(observation["depth"]).shape[1:3]
        poses = np.asarray(observation["candidate_poses"], dtype=np.float64)[mask]
        tm: dict[str, float] = {}
        gain = breyer_gain(self.tsdf, box[0], box[1], poses, K, int(w), int(h), self.config, tm)
        scores = np.full(mask.shape, np.nan)
        scores[mask] = gain
        self.last_info.update(box=box)
        self.last_timings = {"map_update": t1 - t0, **tm}
        return scores
