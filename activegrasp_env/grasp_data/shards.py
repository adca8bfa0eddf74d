"""Shard files: a few labelled scenes per compressed ``.npz``, written deterministically and atomically.

A shard holds the scenes ``[first, first + n)`` of a dataset. Per-scene arrays are stacked along a leading
scene axis; per-grasp arrays are concatenated, with ``grasp_offsets`` (n + 1,) giving each scene's rows.

=================  ==================  ==========================================================
key                shape, dtype        meaning
=================  ==================  ==========================================================
scene_index        (n,) int64          index of the scene in the dataset
seed               (n,) int64          the scene generator's seed
scene_json         (n,) str            the scene (objects, poses, target) as :class:`Scene` JSON
target_name        (n,) str            the target object's name
points             (n, 1024, 4) f32    model input ``[x y z l]``, world frame (l = 1 target)
view_poses         (n, 4, 4, 4) f32    world-from-camera poses of the rendered views (NaN padding)
num_views          (n,) int8           rendered views per scene
sdf_points         (n, S, 3) f32       points near the target
sdf                (n, S) f32          signed distance to the true surface (negative inside; NaN: unknown)
grasp_offsets      (n + 1,) int64      rows of scene i: ``grasp_offsets[i]:grasp_offsets[i + 1]``
grasps             (G, 8) f32          ``[x y z qx qy qz qw width]``
success            (G,) bool           lifted and held
outcome            (G,) int8           index into (success, drop, fail, invalid)
reason             (G,) int8           index into ``labelling.REASONS``
source             (G,) int8           index into ``scene_record.SOURCES``
=================  ==================  ==========================================================

The zip entries carry a fixed timestamp, so the same records give byte-identical files.
"""
from __future__ import annotations

import io
import os
import zipfile
from typing import Sequence

import numpy as np

from ..files import atomic_path
from .scene_record import SceneRecord

SHARD_KEYS = ("scene_index", "seed", "scene_json", "target_name", "points", "view_poses", "num_views", "sdf_points",
              "sdf", "grasp_offsets", "grasps", "success", "outcome", "reason", "source")


def shard_name(index: int) -> str:
    """File name of shard ``index``."""
    return f"shard_{index:05d}.npz"


def pack(records: Sequence[SceneRecord], first: int) -> dict[str, np.ndarray]:
    """The arrays of a shard holding ``records`` as scenes ``first, first + 1, ...``."""
    counts = [len(r.grasps) for r in records]
    return {
        "scene_index": np.arange(first, first + len(records), dtype=np.int64),
        "seed": np.array([r.seed for r in records], dtype=np.int64),
        "scene_json": np.array([r.scene_json for r in records]),
        "target_name": np.array([r.target_name for r in records]),
        "points": np.stack([r.points for r in records]).astype(np.float32),
        "view_poses": np.stack([r.view_poses for r in records]).astype(np.float32),
        "num_views": np.array([r.num_views for r in records], dtype=np.int8),
        "sdf_points": np.stack([r.sdf_points for r in records]).astype(np.float32),
        "sdf": np.stack([r.sdf for r in records]).astype(np.float32),
        "grasp_offsets": np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        "grasps": np.concatenate([r.grasps for r in records]).astype(np.float32).reshape(-1, 8),
        "success": np.concatenate([r.success for r in records]).astype(bool),
        "outcome": np.concatenate([r.outcome for r in records]).astype(np.int8),
        "reason": np.concatenate([r.reason for r in records]).astype(np.int8),
        "source": np.concatenate([r.source for r in records]).astype(np.int8),
    }


def write_shard(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write a compressed shard atomically (temp file, then rename) with fixed zip timestamps."""
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key in SHARD_KEYS:
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(arrays[key]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


def read_shard(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """All arrays of a shard; ValueError naming the file if it is corrupt or incomplete."""
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in SHARD_KEYS if k not in z.files]
            if missing:
                raise ValueError(f"missing arrays {missing}")
            return {k: z[k] for k in SHARD_KEYS}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"{path}: not a readable grasp-data shard ({e})") from e


def shard_ok(path: str | os.PathLike, first: int, n: int) -> bool:
    """True when the file is a complete shard of scenes ``[first, first + n)``."""
    try:
        a = read_shard(path)
    except ValueError:
        return False
    return a["scene_index"].tolist() == list(range(first, first + n))
