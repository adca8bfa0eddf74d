"""Generate scene files (JSON) from consecutive seeds: the fixed benchmark scenes, or a scene pool.

Fixed benchmark scenes (seeds 0-9, loaded by the benchmark protocol)::

    python -m benchmarks.make_scenes --object-set ycb --count 10 --out assets/scenes/ycb

The scene pool that seeded env resets draw from (``scene_source="pool"``; seeds 1000-1199, disjoint
from the benchmark scenes)::

    python -m benchmarks.make_scenes --pool --object-set ycb     # -> assets/scenes/pool/ycb

Both write one ``NNNN.json`` per seed and an ``index.json`` (object set, objects per scene, the object
names used, and per scene its file, seed and target).

``--append`` adds scenes to an existing directory without touching its scene files: the new seeds must not
be there yet, and ``index.json`` lists the old and the new scenes, by seed. The protocol's scenes 10-19::

    python -m benchmarks.make_scenes --object-set ycb --first-seed 10 --count 10 --append --out assets/scenes/ycb
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

POOL_FIRST_SEED = 1000
"""First seed of the shipped scene pools (the fixed benchmark scenes use seeds 0-9)."""
POOL_COUNT = 200
"""Scenes per shipped pool."""


def main(argv: list[str] | None = None) -> None:
    """Write ``count`` scenes (seeds ``first_seed`` ...) and an index file."""
    from dataclasses import replace

    from activegrasp_env.config import WorldConfig
    from activegrasp_env.scene import shipped_pool_dir
    from activegrasp_env.world import World

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object-set", default="procedural", choices=["procedural", "ycb"])
    ap.add_argument("--pool", action="store_true",
                    help=f"write the shipped scene pool: defaults --count {POOL_COUNT}, --first-seed {POOL_FIRST_SEED}, "
                         "--out assets/scenes/pool/<set>")
    ap.add_argument("--count", type=int, default=None, help="number of scenes (default 20, or the pool's size)")
    ap.add_argument("--first-seed", type=int, default=None, help="seed of the first scene (default 0, or the pool's)")
    ap.add_argument("--num-objects", type=int, default=None, help="objects per scene (default: SceneConfig's, 10)")
    ap.add_argument("--out", default=None, help="output directory (required unless --pool)")
    ap.add_argument("--append", action="store_true",
                    help="keep the scenes already in --out and add the new seeds to its index.json (existing files "
                         "are never rewritten; a seed already there is an error)")
    a = ap.parse_args(argv)
    count = a.count if a.count is not None else (POOL_COUNT if a.pool else 20)
    first = a.first_seed if a.first_seed is not None else (POOL_FIRST_SEED if a.pool else 0)
    if a.out is None and not a.pool:
        ap.error("--out is required (or use --pool)")
    out = Path(a.out) if a.out is not None else shipped_pool_dir(a.object_set)
    out.mkdir(parents=True, exist_ok=True)
    config = WorldConfig(object_set=a.object_set)
    if a.num_objects is not None:
        config = replace(config, scene=replace(config.scene, num_objects=a.num_objects))
    index, names = [], set()
    if a.append:
        index, names = _existing_index(out, a.object_set, config.scene.num_objects, range(first, first + count))
    with World(config) as world:
        for seed in tqdm(range(first, first + count), desc=f"{a.object_set} scenes"):
            scene = world.generate_scene(seed)
            name = f"{seed:04d}.json"
            scene.save(out / name)
            index.append({"file": name, "seed": seed, "target": scene.target_name})
            index.sort(key=lambda e: e["seed"])
            names.update(o.name for o in scene.objects)
            # Rewritten after every scene: an interrupted run leaves a valid (smaller) set of scenes.
            _write_index(out, a.object_set, config.scene.num_objects, names, index)
    print(f"wrote {count} scenes to {out} ({len(index)} in its index)")


def _existing_index(out: Path, object_set: str, num_objects: int, new_seeds: range) -> tuple[list[dict], set[str]]:
    """The entries and object names of ``out/index.json`` (for ``--append``), checked against the new scenes."""
    from activegrasp_env.scene import Scene

    path = out / "index.json"
    if not path.is_file():
        return [], set()
    meta = json.loads(path.read_text())
    if meta.get("object_set") != object_set:
        raise SystemExit(f"--append: {path} holds object set {meta.get('object_set')!r}, not {object_set!r}")
    if meta.get("num_objects", num_objects) != num_objects:
        raise SystemExit(f"--append: {path} holds scenes of {meta['num_objects']} objects, not {num_objects}")
    index, names = list(meta.get("scenes", [])), set(meta.get("object_names", []))
    taken = sorted({e["seed"] for e in index} & set(new_seeds))
    clash = [f"{s:04d}.json" for s in new_seeds if (out / f"{s:04d}.json").exists()]
    if taken or clash:
        raise SystemExit(f"--append: seeds {taken or ''} / files {clash or ''} are already in {out}; "
                         "choose other seeds with --first-seed (existing scenes are never rewritten)")
    for e in index:  # an older index has no object_names: read them from its scene files
        scene = Scene.load(out / e["file"])
        if len(scene.objects) != num_objects:
            raise SystemExit(f"--append: {out / e['file']} has {len(scene.objects)} objects, not {num_objects}")
        names.update(o.name for o in scene.objects)
    return index, names


def _write_index(out: Path, object_set: str, num_objects: int, names: set[str], index: list[dict]) -> None:
    """Write ``index.json``: object set, objects per scene, object names used, and the scene entries."""
    meta = {"object_set": object_set, "num_objects": num_objects, "object_names": sorted(names), "scenes": index}
    tmp = out / "index.json.tmp"
    tmp.write_text(json.dumps(meta, indent=1) + "\n")
    tmp.replace(out / "index.json")


if __name__ == "__main__":
    main()
