"""A geometric baseline: antipodal grasps sampled on the observed points of the target.

Observation-only (numpy + scipy): nothing here imports pybullet or the world.

Pipeline of :class:`AntipodalGraspPolicy`:

1. Unproject every view (world frame), split target (``target_mask``) and scene points, crop the scene
   around the target, voxel-downsample both.
2. Estimate target normals by PCA on the k nearest neighbours, oriented toward the cameras that saw them.
3. Sample anchor points; for each, find the partner point that makes the most antipodal pair within the
   friction cone and no wider than ``max_width - 2 * width_clearance``.
4. For each pair, grasp frames with the closing axis (grasp y) along the pair, the approach (grasp z)
   perpendicular to it: the most top-down one and a few rotations about y, kept if within
   ``max_tilt_deg`` of straight down; the centre at the pair midpoint, optionally pushed along the approach.
5. Rank by a pre-score (antipodality, approach prior, centring), then check, best first, a box model of the
   two fingers and the palm (swept back along the approach by the pre-grasp distance) against all observed
   points except the target points between the fingers; non-target points between the fingers count as
   collisions. Collision-free grasps get a final score (+ clearance, + how deep the fingers enclose the
   target), are sorted, de-duplicated, and returned.

Grasp frame convention (see :mod:`activegrasp_env.types`): position midway between the fingertip pads,
approach along +z, fingers close along y, quaternion (x, y, z, w).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from activegrasp_env.geometry import matrices_to_quats
from activegrasp_env.types import RGBDView

from ..perception.pointcloud import box_sq_distance, estimate_normals, view_points, voxel_downsample
from .base import GraspPolicy, empty_grasps


@dataclass(frozen=True)
class AntipodalConfig:
    """Parameters of :class:`AntipodalGraspPolicy`; lengths in metres, angles in degrees."""

    num_samples: int = 300
    """Anchor points sampled on the target per call (each yields at most one antipodal pair)."""
    friction_cone_deg: float = 25.0
    """Half-angle of the friction cone: both contact normals must be within it of the closing axis."""
    max_width: float = 0.08
    """Maximum gripper opening (the Panda's 8 cm)."""
    width_clearance: float = 0.01
    """Opening added on each side of the pair (the pair may be at most ``max_width - 2 * this`` wide)."""
    min_pair_distance: float = 0.006
    """Pairs closer than this are rejected (both points on the same surface patch)."""
    ray_pairs: bool = True
    """Also make pairs from an anchor and its inward normal ray when no observed partner exists (far side unseen)."""
    ray_max_normal_tilt_deg: float = 30.0
    """Ray pairs only from anchors whose normal is within this of horizontal."""
    ray_slab_halfwidth: float = 0.008
    """Half-width of the vertical slab around the ray in which target points tell how far the object reaches."""
    ray_pair_quality: float = 0.4
    """Antipodality score given to ray pairs (observed pairs score 0..1)."""
    voxel_size: float = 0.004
    """Voxel edge for downsampling the target points."""
    scene_voxel_size: float = 0.006
    """Voxel edge for downsampling the (non-target) scene points used for collision checks."""
    scene_crop_radius: float = 0.26
    """Scene points farther than this from the target's centroid are ignored."""
    normal_neighbours: int = 12
    """Neighbours used for the PCA normal of each target point."""
    max_tilt_deg: float = 60.0
    """Approach directions more than this away from straight down (-z) are not considered."""
    approach_angles_deg: tuple[float, ...] = (0.0, -25.0, 25.0, -50.0, 50.0)
    """Rotations about the closing axis, relative to the most top-down approach, that are tried."""
    depth_offsets: tuple[float, ...] = (0.0, 0.012)
    """Shifts of the grasp centre from the pair midpoint along the approach (deeper), tried per frame."""
    finger_depth: float = 0.039
    """Distance from the palm face to the grasp centre along the approach (Panda: the hand's collision mesh
    ends 0.039 m behind the grasp frame)."""
    finger_tip: float = 0.008
    """How far the fingertips reach beyond the grasp centre along the approach."""
    finger_thickness: float = 0.026
    """Finger size along the closing axis (the Panda finger's collision mesh, widest at its base)."""
    finger_breadth: float = 0.021
    """Finger size along the grasp x axis."""
    palm_size: tuple[float, float, float] = (0.064, 0.208, 0.092)
    """Palm box (x, y, z) behind the fingers: the Panda hand's collision mesh."""
    approach_sweep: float = 0.10
    """The gripper model is swept back along the approach by this much (the world's pre-grasp distance)."""
    collision_margin: float = 0.004
    """Observed points closer than this to the gripper model count as collisions."""
    clearance_cap: float = 0.02
    """Clearance beyond this earns no extra score."""
    max_table_z: float = 0.0
    """Height of the table top; the fingertips and palm corners must stay ``collision_margin`` above it."""
    table_band: float = 0.004
    """Non-target points lower than ``max_table_z + table_band`` are taken as the table and not checked point-wise."""
    w_antipodal: float = 1.0
    """Score weight of antipodality (1 when both normals lie on the closing axis, 0 at the cone's edge)."""
    w_approach: float = 1.0
    """Score weight of the approach prior: cos(angle from straight down)."""
    w_side: float = 0.3
    """Score weight of approaching away from the robot base (from the robot's side), the arm being at the origin."""
    w_centring: float = 0.5
    """Score weight of the pair midpoint being near the target's centroid (horizontal distance)."""
    centring_scale: float = 0.04
    """Length scale of the centring term exp(-d / scale)."""
    w_clearance: float = 0.4
    """Score weight of the distance between the fingers/palm and the nearest observed point."""
    w_enclosure: float = 0.6
    """Score weight of how deep the target reaches between the fingers (toward the palm), up to ``enclosure_cap``."""
    enclosure_cap: float = 0.03
    """Enclosure depth beyond this earns no extra score."""
    max_checked: int = 1024
    """At most this many candidates (best pre-score first) are collision-checked per call."""
    check_chunk: int = 128
    """Candidates collision-checked per vectorised batch."""
    nms_distance: float = 0.008
    """Grasps whose centres are closer than this and whose frames are within ``nms_angle_deg`` are duplicates."""
    nms_angle_deg: float = 20.0
    """See ``nms_distance``."""
    seed: int = 0
    """Seed of the sampler when a call passes ``seed=None``."""

    def __post_init__(self) -> None:
        if self.num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {self.num_samples}")
        if not 0.0 < self.friction_cone_deg < 90.0:
            raise ValueError(f"friction_cone_deg must be in (0, 90), got {self.friction_cone_deg}")
        if not 0.0 < self.max_width <= 0.08:
            raise ValueError(f"max_width must be in (0, 0.08], got {self.max_width}")
        if self.max_width - 2 * self.width_clearance <= self.min_pair_distance:
            raise ValueError("max_width - 2 * width_clearance must exceed min_pair_distance")
        if self.voxel_size <= 0 or self.scene_voxel_size <= 0:
            raise ValueError("voxel sizes must be positive")
        if not 0.0 < self.max_tilt_deg <= 90.0:
            raise ValueError(f"max_tilt_deg must be in (0, 90], got {self.max_tilt_deg}")
        if not self.approach_angles_deg or not self.depth_offsets:
            raise ValueError("approach_angles_deg and depth_offsets must not be empty")
        if self.normal_neighbours < 3:
            raise ValueError("normal_neighbours must be >= 3")


class AntipodalGraspPolicy(GraspPolicy):
    """Antipodal grasps on the fused target points of one or more RGB-D views (see the module docstring)."""

    name = "antipodal"

    def __init__(self, config: AntipodalConfig | None = None):
        self.config = config or AntipodalConfig()
        self.last_info: dict = {}
        """Counts of the last call (points, pairs, candidates checked, collision-free), for diagnostics."""

    # -- public -----------------------------------------------------------------------------------------------
    def __call__(self, views: Sequence[RGBDView], max_grasps: int = 16, seed: int | None = None) -> np.ndarray:
        """(max_grasps, 8) ranked grasps [x, y, z, qx, qy, qz, qw, width] in the world frame, NaN-padded rows.

        No views, or no target pixel in any view, or no feasible antipodal grasp: all rows are NaN (the
        world then reports Invalid, "no grasp given"). Malformed views raise ValueError.
        """
        if isinstance(max_grasps, bool) or not isinstance(max_grasps, (int, np.integer)) or max_grasps < 1:
            raise ValueError(f"max_grasps must be a positive integer, got {max_grasps!r}")
        if isinstance(views, RGBDView):
            views = [views]
        out = empty_grasps(int(max_grasps))
        self.last_info = {"target_points": 0, "pairs": 0, "checked": 0, "feasible": 0}
        if views is None or len(views) == 0:
            return out
        cfg = self.config
        rng = np.random.default_rng(cfg.seed if seed is None else seed)
        tgt, tdir, scn, _ = view_points(views)
        if len(tgt) < cfg.normal_neighbours:
            return out
        tgt, tdir = voxel_downsample(tgt, cfg.voxel_size, tdir)
        centroid = tgt.mean(axis=0)
        # The table top is modelled analytically (see _check); its points are dropped.
        near = np.linalg.norm(scn - centroid, axis=1) < cfg.scene_crop_radius
        scn = voxel_downsample(scn[near & (scn[:, 2] > cfg.max_table_z + cfg.table_band)], cfg.scene_voxel_size)
        self.last_info["target_points"] = len(tgt)
        if len(tgt) < cfg.normal_neighbours:
            return out
        normals = estimate_normals(tgt, tdir, cfg.normal_neighbours)
        pairs = self._sample_pairs(tgt, normals, rng)
        self.last_info["pairs"] = len(pairs[0])
        if len(pairs[0]) == 0:
            return out
        cand = self._frames(tgt, pairs, centroid)
        if len(cand["pos"]) == 0:
            return out
        keep = self._check(cand, tgt, scn, int(max_grasps))
        if not np.any(keep):
            return out
        order = np.argsort(-cand["score"][keep], kind="stable")
        idx = np.nonzero(keep)[0][order]
        idx = self._nms(cand, idx, int(max_grasps))
        self.last_info["feasible"] = int(keep.sum())
        q = matrices_to_quats(cand["R"][idx])
        rows = np.concatenate([cand["pos"][idx], q, cand["width"][idx, None]], axis=1)
        out[: len(rows)] = rows
        return out

    # -- steps ------------------------------------------------------------------------------------------------
    def _sample_pairs(self, pts: np.ndarray, normals: np.ndarray, rng: np.random.Generator):
        """(first contacts, second contacts, quality in [0, 1]) of antipodal pairs (observed and ray-cast)."""
        cfg = self.config
        n = len(pts)
        a = rng.choice(n, size=min(n, cfg.num_samples), replace=False)
        a.sort()
        cos_cone = math.cos(math.radians(cfg.friction_cone_deg))
        max_d = cfg.max_width - 2 * cfg.width_clearance
        D = pts[None, :, :] - pts[a][:, None, :]  # anchor -> partner
        dist = np.linalg.norm(D, axis=2)
        ok = (dist >= cfg.min_pair_distance) & (dist <= max_d)
        dh = D / np.where(dist > 0, dist, 1.0)[..., None]
        c1 = -np.einsum("ai,ani->an", normals[a], dh)  # anchor pushes inward along -n_a
        c2 = np.einsum("ni,ani->an", normals, dh)  # partner's outward normal along the pair
        qual = np.where(ok, np.minimum(c1, c2), -np.inf)
        # Small seeded jitter so ties between equally good partners are broken by the generator.
        qual = qual + rng.uniform(0.0, 1e-3, size=qual.shape)
        j = np.argmax(qual, axis=1)
        best = qual[np.arange(len(a)), j]
        good = best >= cos_cone
        quality = np.clip((np.minimum(c1, c2)[np.nonzero(good)[0], j[good]] - cos_cone) / (1 - cos_cone), 0.0, 1.0)
        p1, p2 = [pts[a[good]]], [pts[j[good]]]
        quals = [quality]
        if cfg.ray_pairs:
            # Anchors without an observed partner: cast the inward normal ray through the object. The far
            # contact is put where the target's points (within a vertical slab around the ray) end along it:
            # the far side is often unseen, but the top face shows how far the object reaches.
            lone = ~good
            la = a[lone]
            inward = -normals[la]
            inward[:, 2] = 0.0
            hn = np.linalg.norm(inward, axis=1)
            horiz = hn > math.sin(math.radians(90.0 - cfg.ray_max_normal_tilt_deg))
            la, inward, hn = la[horiz], inward[horiz], hn[horiz]
            if len(la):
                inward /= hn[:, None]
                lateral = np.cross(inward, np.array([0.0, 0.0, 1.0]))
                Dl = D[np.nonzero(lone)[0][horiz]]
                t = np.einsum("ani,ai->an", Dl, inward)
                lat = np.abs(np.einsum("ani,ai->an", Dl, lateral))
                inslab = (lat < cfg.ray_slab_halfwidth) & (t > 0) & (t <= max_d + cfg.voxel_size)
                ext = np.where(inslab, t, -np.inf).max(axis=1)
                ok = (ext >= cfg.min_pair_distance) & (ext <= max_d)
                if np.any(ok):
                    p1.append(pts[la[ok]])
                    p2.append(pts[la[ok]] + inward[ok] * ext[ok, None])
                    quals.append(np.full(int(ok.sum()), cfg.ray_pair_quality))
        return np.concatenate(p1), np.concatenate(p2), np.concatenate(quals)

    def _frames(self, pts: np.ndarray, pairs, centroid: np.ndarray) -> dict:
        """Candidate grasps (several approaches and depths per pair) with their pre-scores."""
        cfg = self.config
        p1, p2, quality = pairs
        mid = (p1 + p2) / 2
        y = p2 - p1
        d = np.linalg.norm(y, axis=1)
        y /= d[:, None]
        down = np.array([0.0, 0.0, -1.0])
        zt = down[None] - (y @ down)[:, None] * y  # most top-down approach perpendicular to y
        zn = np.linalg.norm(zt, axis=1)
        ok = zn > 0.2  # a (near-)vertical closing axis has no top-down-ish approach
        y, zt, mid, d, quality = y[ok], zt[ok] / zn[ok, None], mid[ok], d[ok], quality[ok]
        b = np.cross(y, zt)
        ang = np.radians(np.asarray(cfg.approach_angles_deg, dtype=np.float64))
        offs = np.asarray(cfg.depth_offsets, dtype=np.float64)
        P, A, O = len(mid), len(ang), len(offs)
        z = np.cos(ang)[None, :, None] * zt[:, None, :] + np.sin(ang)[None, :, None] * b[:, None, :]  # (P, A, 3)
        z = np.broadcast_to(z[:, :, None, :], (P, A, O, 3)).reshape(-1, 3)
        yy = np.broadcast_to(y[:, None, None, :], (P, A, O, 3)).reshape(-1, 3).copy()
        mm = np.broadcast_to(mid[:, None, None, :], (P, A, O, 3)).reshape(-1, 3)
        off = np.broadcast_to(offs[None, None, :], (P, A, O)).reshape(-1)
        dd = np.broadcast_to(d[:, None, None], (P, A, O)).reshape(-1)
        qq = np.broadcast_to(quality[:, None, None], (P, A, O)).reshape(-1)
        cos_down = z @ down
        keep = cos_down >= math.cos(math.radians(cfg.max_tilt_deg)) - 1e-9
        z, yy, mm, off, dd, qq, cos_down = z[keep], yy[keep], mm[keep], off[keep], dd[keep], qq[keep], cos_down[keep]
        pos = mm + off[:, None] * z
        # Canonical sign of the (symmetric) finger pair: grasp x points away from the robot base.
        radial = np.concatenate([pos[:, :2], np.zeros((len(pos), 1))], axis=1)
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
        x = np.cross(yy, z)
        flip = np.einsum("ni,ni->n", x, radial) < 0
        yy[flip] *= -1
        x[flip] *= -1
        R = np.stack([x, yy, z], axis=2)
        side = np.maximum(0.0, np.einsum("ni,ni->n", z, radial))
        centring = np.exp(-np.linalg.norm((mm - centroid)[:, :2], axis=1) / cfg.centring_scale)
        score = cfg.w_antipodal * qq + cfg.w_approach * cos_down + cfg.w_side * side + cfg.w_centring * centring
        width = np.minimum(cfg.max_width, dd + 2 * cfg.width_clearance)
        return {"pos": pos, "R": R, "width": width, "score": score}

    def _above_table(self, R: np.ndarray, c: np.ndarray, w: np.ndarray) -> np.ndarray:
        """True where the fingertips and the palm's front corners stay above the table at the grasp pose."""
        cfg = self.config
        fd, tip, ft, fb = cfg.finger_depth, cfg.finger_tip, cfg.finger_thickness, cfg.finger_breadth
        px, py, _ = cfg.palm_size
        low = np.full(len(c), np.inf)
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                for lx, ly, lz in ((fb / 2, w / 2 + ft, tip), (px / 2, np.full(len(c), py / 2), -fd)):
                    loc = np.stack(np.broadcast_arrays(sx * lx, sy * ly, lz), axis=1).astype(np.float64)
                    low = np.minimum(low, np.einsum("nj,nj->n", R[:, 2, :], loc) + c[:, 2])
        return low > cfg.max_table_z + cfg.collision_margin

    def _check(self, cand: dict, tgt: np.ndarray, scn: np.ndarray, max_grasps: int) -> np.ndarray:
        """Collision-check the best candidates (in pre-score order); add clearance and enclosure to their scores.

        Returns a bool mask of the collision-free candidates (unchecked ones are False).
        """
        cfg = self.config
        m = cfg.collision_margin
        n = len(cand["pos"])
        tgt_c = voxel_downsample(tgt, cfg.scene_voxel_size)
        pts = np.concatenate([tgt_c, scn]).astype(np.float32)  # float32: twice as fast, ample for mm checks
        is_t = np.zeros(len(pts), dtype=bool)
        is_t[: len(tgt_c)] = True
        fd, tip, ft, fb = cfg.finger_depth, cfg.finger_tip, cfg.finger_thickness, cfg.finger_breadth
        px, py, pz = cfg.palm_size
        sweep = cfg.approach_sweep
        keep = np.zeros(n, dtype=bool)
        above_all = self._above_table(cand["R"], cand["pos"], cand["width"])
        order = np.argsort(-cand["score"], kind="stable")
        order = order[above_all[order]][: cfg.max_checked]
        enough = max(4 * max_grasps, 32)
        rej = {"table": int((~above_all).sum()), "collision": 0, "no_target_between": 0}
        checked = 0
        for s in range(0, len(order), cfg.check_chunk):
            idx = order[s : s + cfg.check_chunk]
            R, c, w = cand["R"][idx].astype(np.float32), cand["pos"][idx].astype(np.float32), cand["width"][idx].astype(np.float32)
            checked += len(idx)
            above = above_all[idx]
            q = (pts[None, :, :] - c[:, None, :]) @ R  # (n, P, 3) grasp-frame points
            ax, ay, az = np.abs(q[..., 0]), np.abs(q[..., 1]), q[..., 2]
            half = w[:, None] / 2
            # Fingers (swept back along the approach), the symmetric pair folded onto +y.
            qf = np.stack([ax, ay, az], axis=-1)
            lo_f = np.stack(np.broadcast_arrays(0.0 * half, half, np.full_like(half, -fd - sweep)), -1)
            hi_f = np.stack(np.broadcast_arrays(np.full_like(half, fb / 2), half + ft, np.full_like(half, tip)), -1)
            d_f = box_sq_distance(qf, lo_f, hi_f)
            lo_p = np.array([0.0, 0.0, -fd - pz - sweep])
            hi_p = np.array([px / 2, py / 2, -fd])
            d_p = box_sq_distance(qf, lo_p, hi_p)
            between = (ax <= fb / 2 + m) & (ay < half - 1e-4) & (az >= -fd) & (az <= tip + m)
            d_all = np.minimum(np.where(between, np.inf, d_f), d_p)
            d_all = np.where(between & ~is_t[None, :], 0.0, d_all)  # another object between the fingers
            clearance = np.sqrt(d_all.min(axis=1))  # squared distances until here
            free = above & (clearance > m)
            zt = np.where(between & is_t[None, :], az, np.inf).min(axis=1)  # target point nearest the palm
            has_t = np.isfinite(zt)
            free &= has_t
            enclosure = np.clip(-np.where(has_t, zt, 0.0), 0.0, cfg.enclosure_cap) / cfg.enclosure_cap
            cand["score"][idx] += cfg.w_clearance * np.minimum(clearance, cfg.clearance_cap) / cfg.clearance_cap
            cand["score"][idx] += cfg.w_enclosure * enclosure
            keep[idx] = free
            rej["collision"] += int((above & (clearance <= m)).sum())
            rej["no_target_between"] += int((above & (clearance > m) & ~has_t).sum())
            if keep.sum() >= enough:
                break
        self.last_info["checked"] = checked
        self.last_info["rejected"] = rej
        return keep

    def _nms(self, cand: dict, idx: np.ndarray, k: int) -> np.ndarray:
        """Greedy de-duplication of the score-sorted indices; at most k survive."""
        cfg = self.config
        cos_a = math.cos(math.radians(cfg.nms_angle_deg))
        chosen: list[int] = []
        for i in idx:
            p, R = cand["pos"][i], cand["R"][i]
            dup = False
            for j in chosen:
                if (
                    np.linalg.norm(p - cand["pos"][j]) < cfg.nms_distance
                    and R[:, 2] @ cand["R"][j][:, 2] > cos_a
                    and abs(R[:, 1] @ cand["R"][j][:, 1]) > cos_a
                ):
                    dup = True
                    break
            if not dup:
                chosen.append(int(i))
                if len(chosen) == k:
                    break
        return np.array(chosen, dtype=np.int64)
