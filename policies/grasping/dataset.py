"""A PyTorch ``Dataset`` over grasp-data shards (made by ``activegrasp data generate``; see ``docs/grasp_data.md``).

One item is one scene: the model's input points, its labelled grasps and its SDF samples. Splits are by
*object*: ``"train"`` and ``"val"`` scenes have disjoint target objects (the manifest lists the validation
objects); a dataset made on YCB objects is the ``"test"`` split. Reads files only (no simulator).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

SPLITS = ("train", "val", "test", "all")
_PER_SCENE = ("points", "sdf_points", "sdf", "scene_index", "target_name", "scene_json")
_PER_GRASP = ("grasps", "success", "outcome", "reason", "source")


def _load(path: Path) -> dict[str, np.ndarray]:
    keys = (*_PER_SCENE, *_PER_GRASP, "grasp_offsets")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in keys}
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise ValueError(f"{path}: not a readable grasp-data shard ({e}); regenerate it with activegrasp data generate") from e


class GraspDataset(Dataset):
    """Scenes of a grasp dataset directory, filtered by split; items are dicts of tensors.

    Item keys: ``points`` (1024, 4) float32 ``[x y z l]``; ``grasps`` (G, 8) float32; ``success`` (G,) bool;
    ``outcome``, ``reason``, ``source`` (G,) int64 codes (names in the manifest); ``sdf_points`` (S, 3) and
    ``sdf`` (S,) float32; ``scene_index``, ``target_name`` and ``scene_json`` (the scene, to rebuild it in a world). ``G`` varies by scene: batch with
    :func:`collate_scenes` or sample a fixed number of grasps per scene in the training loop.
    """

    def __init__(self, root: str | os.PathLike, split: str = "train"):
        self.root = Path(root)
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        mpath = self.root / "manifest.json"
        if not mpath.is_file():
            raise FileNotFoundError(f"{self.root} has no manifest.json: make a dataset with "
                                    f"activegrasp data generate --out {self.root} --scenes N")
        self.manifest = json.loads(mpath.read_text())
        test = bool(self.manifest["split"]["test"])
        if split == "test" and not test:
            raise ValueError(f"{self.root} is a training dataset ({self.manifest['object_set']}); its splits are 'train' and 'val'")
        if split in ("train", "val") and test:
            raise ValueError(f"{self.root} is a test dataset (YCB objects): use split='test'")
        val = set(self.manifest["split"]["val_objects"])
        self.split = split
        self._shards = [_load(self.root / name) for name in sorted(self.manifest["shards"])]
        self._items: list[tuple[int, int]] = []
        for s, a in enumerate(self._shards):
            for i, name in enumerate(a["target_name"].tolist()):
                if split in ("all", "test") or (name in val) == (split == "val"):
                    self._items.append((s, i))

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, k: int) -> dict:
        s, i = self._items[k]
        a = self._shards[s]
        lo, hi = int(a["grasp_offsets"][i]), int(a["grasp_offsets"][i + 1])
        out = {key: torch.from_numpy(np.ascontiguousarray(a[key][i])) for key in ("points", "sdf_points", "sdf")}
        out["scene_index"] = int(a["scene_index"][i])
        out["target_name"] = str(a["target_name"][i])
        out["scene_json"] = str(a["scene_json"][i])
        out["grasps"] = torch.from_numpy(a["grasps"][lo:hi].copy())
        out["success"] = torch.from_numpy(a["success"][lo:hi].copy())
        for key in ("outcome", "reason", "source"):
            out[key] = torch.from_numpy(a[key][lo:hi].astype(np.int64))
        return out

    def targets(self) -> list[str]:
        """Target object names of the items, in order."""
        return [str(self._shards[s]["target_name"][i]) for s, i in self._items]

    def success_ratio(self) -> float:
        """Share of successful grasps over the split."""
        n = sum(int(self._shards[s]["grasp_offsets"][i + 1] - self._shards[s]["grasp_offsets"][i]) for s, i in self._items)
        k = sum(int(self[j]["success"].sum()) for j in range(len(self)))
        return k / max(n, 1)


_SAME = ("outcomes", "reasons", "sources")


def open_split(roots: "str | os.PathLike | Sequence[str | os.PathLike]", split: str = "train") -> Dataset:
    """The ``split`` of one dataset, or of several concatenated in the order given (e.g. a mined round and a round
    on other scenes). Datasets that are joined must agree on the label codes (``outcomes``, ``reasons``,
    ``sources``), so that a code is the same label in each, and on which of the objects they share are held out
    for validation, so that no dataset trains on another's validation objects. Their object sets may differ (e.g.
    ``"training"`` and ``"shapes"``: the validation objects are chosen by a hash of the name, so they agree on the
    objects both hold). Otherwise a ``ValueError`` names the field that differs."""
    from torch.utils.data import ConcatDataset

    roots = [roots] if isinstance(roots, (str, os.PathLike)) else list(roots)
    if not roots:
        raise ValueError("open_split needs at least one dataset directory")
    parts = [GraspDataset(r, split) for r in roots]
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    for i, ds in enumerate(parts):
        for key in _SAME:
            if ds.manifest.get(key) != first.manifest.get(key):
                raise ValueError(f"{ds.root} and {first.root} differ in {key!r}: only datasets with the same label "
                                 "codes can be joined")
        for other in parts[:i]:
            val_a, val_b = (set(d.manifest["split"]["val_objects"]) for d in (ds, other))
            if "objects" in ds.manifest and "objects" in other.manifest:  # else: the whole lists must agree
                shared = set(ds.manifest["objects"]) & set(other.manifest["objects"])
                val_a, val_b = val_a & shared, val_b & shared
            if val_a != val_b:
                some = sorted(val_a ^ val_b)[:3]
                raise ValueError(f"{ds.root} and {other.root} hold out different validation objects among the objects "
                                 f"both hold (e.g. {some}): joining them would train on the other's validation objects")
    return ConcatDataset(parts)


def collate_scenes(items: list[dict]) -> dict:
    """Stack the fixed-size per-scene tensors; keep the per-grasp tensors as lists (their lengths differ)."""
    out = {key: torch.stack([it[key] for it in items]) for key in ("points", "sdf_points", "sdf")}
    for key in ("grasps", "success", "outcome", "reason", "source", "target_name", "scene_index", "scene_json"):
        out[key] = [it[key] for it in items]
    return out
