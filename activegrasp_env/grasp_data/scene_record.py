"""One labelled scene: the clutter, its rendered views, the model's input points, SDF samples, labelled grasps.

:func:`make_scene_record` is the whole per-scene pipeline; it is deterministic given the world's settings
and the two seeds (scene, sampling), whatever ran in the world before. The world is used only through
:class:`~activegrasp_env.world_api.RecordingWorld`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import look_at
from ..objects.meshes import body_mesh
from ..point_sets import BACKGROUND_RADIUS, NUM_POINTS, model_input_points
from ..types import Outcome
from .candidates import CandidateConfig, antipodal_candidates, perturbed, random_near
from .labelling import REASONS, LabelConfig, Labeller

if TYPE_CHECKING:
    from ..world_api import RecordingWorld

SOURCES = ("antipodal", "hard_negative", "easy_negative", "on_policy")
"""Where a candidate came from (the ``source`` code of each grasp). ``on_policy``: a grasp a trained policy ranked
first, labelled by ``activegrasp data mine`` (:mod:`.mining`); ``data generate`` never makes one."""
MAX_VIEWS = 4
VIEW_MODES = ("random", "protocol")
"""How a scene's views are placed (:attr:`DataConfig.view_mode`)."""


@dataclass(frozen=True)
class DataConfig:
    """Everything that defines a grasp dataset (written to its manifest; a resumed run must match it)."""

    object_set: str = "training"
    """Object set of the scenes: ``"training"`` (procedural + primitives) or ``"ycb"`` (the test split)."""
    distractors: tuple[int, int] = (0, 9)
    """Number of objects besides the target, uniform in this inclusive range."""
    views: tuple[int, int] = (1, 4)
    """Rendered views per scene, uniform in this inclusive range (at most 4)."""
    view_radius: tuple[float, float] = (0.3, 0.5)
    """Camera distance from the target centre, metres (uniform), as the env's candidate views."""
    view_elevation_deg: tuple[float, float] = (10.0, 80.0)
    """Camera elevation above the target's horizontal plane, degrees (uniform), azimuth uniform."""
    view_mode: str = "random"
    """``"random"``: every view placed at random around the target (radius, elevation and azimuth as above).
    ``"protocol"``: as a benchmark trial sees the scene: the first two views are the protocol's fixed initial
    views (:func:`~activegrasp_env.protocol.initial_view_poses`, looking at the clutter region, not the target),
    the others random around the target; ``views`` then counts the fixed two (its minimum must be >= 2)."""
    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    keep_collisions: float = 0.25
    """Fraction of the candidates whose hand collides at the grasp pose or along its path that are kept
    (a seeded draw per candidate). Collisions are decided by geometry alone and cost almost nothing to
    label, so thinning them changes only how densely the data covers them, not what their label is."""
    sdf_samples: int = 512
    """SDF samples near the target per scene."""
    num_points: int = NUM_POINTS
    """Model input points per set (target, background)."""
    background_radius: float = BACKGROUND_RADIUS
    """Background input points lie within this distance (m) of the target points' centre."""
    val_fraction: float = 0.15
    """Share of the training objects held out as validation targets (chosen by a hash of the name)."""

    def __post_init__(self) -> None:
        lo, hi = self.distractors
        if not 0 <= lo <= hi <= 9:
            raise ValueError(f"distractors must satisfy 0 <= min <= max <= 9, got {self.distractors}")
        lo, hi = self.views
        if not 1 <= lo <= hi <= MAX_VIEWS:
            raise ValueError(f"views must satisfy 1 <= min <= max <= {MAX_VIEWS}, got {self.views}")
        if self.view_mode not in VIEW_MODES:
            raise ValueError(f"view_mode must be one of {list(VIEW_MODES)}, got {self.view_mode!r}")
        if self.view_mode == "protocol" and lo < 2:
            raise ValueError(f"view_mode 'protocol' renders the 2 fixed initial views first, so views must satisfy "
                             f"2 <= min <= max <= {MAX_VIEWS}, got {self.views}")
        if not 0.0 <= self.keep_collisions <= 1.0:
            raise ValueError(f"keep_collisions must be in [0, 1], got {self.keep_collisions}")


@dataclass
class SceneRecord:
    """The arrays of one labelled scene (see :mod:`activegrasp_env.grasp_data.shards` for the file layout)."""

    seed: int
    scene_json: str
    target_name: str
    points: np.ndarray
    """(2 * num_points, 4) float32 model input ``[x y z l]``, world frame."""
    view_poses: np.ndarray
    """(MAX_VIEWS, 4, 4) float32 world-from-camera poses, NaN beyond ``num_views``."""
    num_views: int
    grasps: np.ndarray
    """(G, 8) float32 rows ``[x y z qx qy qz qw width]``."""
    success: np.ndarray
    """(G,) bool."""
    outcome: np.ndarray
    """(G,) int8 index into ``Outcome`` (success, drop, fail, invalid)."""
    reason: np.ndarray
    """(G,) int8 index into :data:`~activegrasp_env.grasp_data.labelling.REASONS`."""
    source: np.ndarray
    """(G,) int8 index into :data:`SOURCES`."""
    sdf_points: np.ndarray
    """(S, 3) float32 points near the target, world frame."""
    sdf: np.ndarray
    """(S,) float32 signed distance to the target's true surface (m, negative inside); NaN if the mesh is not
    watertight (some YCB scans)."""
    stats: dict = field(default_factory=dict)


def _views(world: RecordingWorld, centre: np.ndarray, n: int, cfg: DataConfig, rng: np.random.Generator) -> list:
    out = []
    if cfg.view_mode == "protocol":
        from ..protocol import ProtocolConfig, initial_view_poses

        out = [world.render(pose) for pose in initial_view_poses(ProtocolConfig())]
    for _ in range(n - len(out)):
        r = rng.uniform(*cfg.view_radius)
        el = np.radians(rng.uniform(*cfg.view_elevation_deg))
        az = rng.uniform(0.0, 2.0 * np.pi)
        eye = centre + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        out.append(world.render(look_at(eye, centre)))
    return out


def _sdf_samples(mesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    n_surf, n_box = int(0.8 * n), n - int(0.8 * n)
    surf, _ = trimesh.sample.sample_surface(mesh, n_surf, seed=int(rng.integers(2**31)))
    scale = np.where(np.arange(n_surf) % 2 == 0, 0.005, 0.02)[:, None]
    near = surf + rng.normal(size=surf.shape) * scale
    lo, hi = mesh.bounds[0] - 0.03, mesh.bounds[1] + 0.03
    pts = np.concatenate([near, rng.uniform(lo, hi, size=(n_box, 3))])
    if not mesh.is_watertight:
        return pts, np.full(len(pts), np.nan)
    return pts, -trimesh.proximity.signed_distance(mesh, pts)  # trimesh: positive inside


def make_scene_record(world: RecordingWorld, seed: int, sample_seed: int, cfg: DataConfig) -> SceneRecord:
    """Generate, render, sample and label one scene in ``world`` (a free-hand world of ``cfg.object_set``)."""
    rng = np.random.default_rng(sample_seed)
    n_obj = 1 + int(rng.integers(cfg.distractors[0], cfg.distractors[1] + 1))
    world.config = replace(world.config, scene=replace(world.config.scene, num_objects=n_obj))
    scene = world.generate_scene(seed)
    o = scene.objects[scene.target]
    spec = world.object_spec(o.name, o.scale)
    mesh = body_mesh(world.client, world.target_id, spec.urdf_path, spec.scale)
    centre = mesh.bounds.mean(0)
    views = _views(world, centre, int(rng.integers(cfg.views[0], cfg.views[1] + 1)), cfg, rng)
    tgt = np.concatenate([v.points_world(v.target_mask.astype(bool)) for v in views])
    bg = np.concatenate([v.points_world(~v.target_mask.astype(bool)) for v in views])
    if len(tgt) == 0:  # the target hides completely in every view: render from straight above
        views.append(world.render(look_at(centre + np.array([0.0, 0.0, 0.4]), centre)))
        views = views[-MAX_VIEWS:]
        tgt = views[-1].points_world(views[-1].target_mask.astype(bool))
        bg = np.concatenate([bg, views[-1].points_world(~views[-1].target_mask.astype(bool))])
    points = model_input_points(tgt, bg, cfg.num_points, cfg.background_radius)
    sdf_pts, sdf = _sdf_samples(mesh, cfg.sdf_samples, rng)

    labeller = Labeller(world, cfg.labels)
    c = cfg.candidates
    anti = antipodal_candidates(mesh, c.antipodal, rng, c)
    labels = labeller.label_all(anti)
    good = anti[[lab.success for lab in labels]]
    hard = perturbed(good if len(good) else anti, c.hard_negatives, rng, c)
    easy = random_near(mesh.bounds, c.easy_negatives, rng, c)
    rows = np.concatenate([anti, hard, easy])
    labels += labeller.label_all(np.concatenate([hard, easy]))
    source = np.repeat(np.arange(3, dtype=np.int8), [len(anti), len(hard), len(easy)])
    keep_draw = rng.random(len(rows))
    keep = np.array([lab.reason != "collision" or u < cfg.keep_collisions for lab, u in zip(labels, keep_draw)], dtype=bool)
    outcomes = list(Outcome)
    kept = [lab for lab, k in zip(labels, keep) if k]
    view_poses = np.full((MAX_VIEWS, 4, 4), np.nan, dtype=np.float32)
    for i, v in enumerate(views):
        view_poses[i] = v.pose
    stats = {
        "candidates": len(rows), "kept": int(keep.sum()), "successes": sum(lab.success for lab in kept),
        "executed": sum(lab.reason not in ("collision", "invalid_row") for lab in labels),
        "collisions": sum(lab.reason == "collision" for lab in labels),
    }
    return SceneRecord(
        seed=int(seed), scene_json=json.dumps(scene.to_dict(), sort_keys=True), target_name=o.name, points=points.astype(np.float32),
        view_poses=view_poses, num_views=len(views), grasps=rows[keep].astype(np.float32),
        success=np.array([lab.success for lab in kept], dtype=bool),
        outcome=np.array([outcomes.index(lab.outcome) for lab in kept], dtype=np.int8),
        reason=np.array([REASONS.index(lab.reason) for lab in kept], dtype=np.int8),
        source=source[keep], sdf_points=sdf_pts.astype(np.float32), sdf=sdf.astype(np.float32), stats=stats,
    )
