"""``activegrasp data generate``: labelled grasp datasets made in our own simulator, in parallel, resumable.

    activegrasp data generate --out data/train --scenes 1000 --workers 2 --seed 0
    activegrasp data generate --out data/ycb_test --object-set ycb --scenes 100 --workers 2 --seed 1
    activegrasp data info data/train

Scene ``i`` of a dataset gets its seeds from ``(seed, i)`` alone, and shard ``j`` always holds scenes
``[j * scenes_per_shard, ...)``, so the files do not depend on the number of workers. Finished shards are
skipped on a rerun (a killed run loses at most the shards in flight); the manifest ``manifest.json``
records the settings, and a rerun with other settings is refused.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..files import atomic_write_text
from ..revision import code_revision
from ..types import Outcome
from .candidates import CandidateConfig
from .labelling import OUTCOMES, REASONS, LabelConfig
from .scene_record import MAX_VIEWS, SOURCES, VIEW_MODES, DataConfig, make_scene_record
from .shards import pack, read_shard, shard_name, shard_ok, write_shard

MANIFEST = "manifest.json"
FORMAT = 1


def scene_seeds(seed: int, index: int) -> tuple[int, int]:
    """(scene generator seed, sampling seed) of scene ``index`` of a dataset made with ``seed``."""
    a, b = np.random.SeedSequence([int(seed), int(index)]).generate_state(2)
    return int(a), int(b)


def val_objects(names: list[str], fraction: float) -> list[str]:
    """The names held out as validation targets: those whose SHA-1 falls in the first ``fraction`` of the range."""
    return sorted(n for n in names if int(hashlib.sha1(n.encode()).hexdigest()[:8], 16) < fraction * 2**32)


def _world(object_set: str):
    from ..config import WorldConfig
    from ..world import World

    return World(WorldConfig(object_set=object_set, gripper="free_hand"))


def settings(cfg: DataConfig, seed: int, scenes_per_shard: int) -> dict:
    """What must match for two runs to write into the same dataset."""
    from ..config import GraspConfig, WorldConfig

    w = WorldConfig()
    return _json_round_trip({"format": FORMAT, "data": asdict(cfg), "seed": int(seed), "scenes_per_shard": int(scenes_per_shard),
            "executor": {"grasp": asdict(GraspConfig()), "time_step": w.time_step, "solver_iterations": w.solver_iterations}})


def upgraded(old: dict) -> dict:
    """A manifest's settings with the :class:`DataConfig` fields added since it was written, at their defaults.

    A field added later defaults to what the code did before it existed, so an older dataset resumes (and
    compares) as it was made."""
    if not isinstance(old, dict) or not isinstance(old.get("data"), dict):
        return old
    defaults = _json_round_trip(asdict(DataConfig()))
    return {**old, "data": {**{k: v for k, v in defaults.items() if k not in old["data"]}, **old["data"]}}


def _json_round_trip(d: dict) -> dict:
    """``d`` as it reads back from the manifest (tuples become lists), so settings compare equal."""
    return json.loads(json.dumps(d))


def run_shard(out: str, index: int, first: int, n: int, seed: int, cfg: DataConfig) -> dict:
    """Make and write shard ``index`` (scenes ``[first, first + n)``); returns its counts."""
    t0 = time.perf_counter()
    world = _world(cfg.object_set)
    try:
        records = [make_scene_record(world, *scene_seeds(seed, i), cfg) for i in range(first, first + n)]
    finally:
        world.close()
    arrays = pack(records, first)
    write_shard(Path(out) / shard_name(index), arrays)
    return _counts(arrays, time.perf_counter() - t0)


def _counts(a: dict, seconds: float = 0.0) -> dict:
    return {"scenes": int(len(a["scene_index"])), "grasps": int(len(a["success"])), "successes": int(a["success"].sum()),
            "seconds": round(float(seconds), 2)}


def generate(out: str | os.PathLike, scenes: int, seed: int = 0, workers: int = 1, cfg: DataConfig = DataConfig(),
             scenes_per_shard: int = 8, progress: bool = True) -> dict:
    """Make (or complete) a dataset in ``out``; returns the manifest."""
    from tqdm import tqdm

    from .. import __version__
    from ..objects import get_object_set

    if scenes < 1 or scenes_per_shard < 1 or workers < 1:
        raise ValueError("scenes, scenes_per_shard and workers must be >= 1")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    want = settings(cfg, seed, scenes_per_shard)
    mpath = out / MANIFEST
    revisions = []
    if mpath.exists():
        old = json.loads(mpath.read_text())
        if upgraded(old.get("settings")) != want:
            raise ValueError(f"{out} holds a dataset made with other settings (see {mpath}); use another --out "
                             "or the same settings to resume")
        revisions = list(old.get("code_revisions", []))
    rev = code_revision() or "unknown (not a git checkout)"
    if rev not in revisions:  # each sitting's code: a resume by a later commit is on record
        revisions.append(rev)
    names = get_object_set(cfg.object_set).names()
    split = {"val_objects": val_objects(names, cfg.val_fraction) if cfg.object_set != "ycb" else [],
             "test": cfg.object_set == "ycb"}
    jobs = [(j, j * scenes_per_shard, min(scenes_per_shard, scenes - j * scenes_per_shard))
            for j in range((scenes + scenes_per_shard - 1) // scenes_per_shard)]
    for stale in out.glob("shard_*.npz.tmp*"):  # partial files of a killed run: never complete, never read
        stale.unlink()
    done, todo = {}, []
    for j, first, n in jobs:
        path = out / shard_name(j)
        if path.exists() and shard_ok(path, first, n):
            done[j] = _counts(read_shard(path))
        else:
            todo.append((j, first, n))
    manifest = {"settings": want, "package_version": __version__, "code_revisions": revisions,
                "object_set": cfg.object_set, "objects": names,
                "split": split, "scenes": scenes, "reasons": list(REASONS), "sources": list(SOURCES),
                "outcomes": list(OUTCOMES), "shards": {}}
    _write_manifest(mpath, manifest, done)
    bar = tqdm(total=scenes, initial=sum(c["scenes"] for c in done.values()), desc="scenes", unit="scene",
               disable=not progress, dynamic_ncols=True)
    t0, new_grasps = time.perf_counter(), 0

    def finished(j: int, counts: dict) -> None:
        nonlocal new_grasps
        done[j] = counts
        new_grasps += counts["grasps"]
        g = sum(c["grasps"] for c in done.values())
        s = sum(c["successes"] for c in done.values())
        bar.update(counts["scenes"])
        bar.set_postfix(grasps=g, grasps_per_s=f"{new_grasps / max(time.perf_counter() - t0, 1e-9):.1f}",
                        success=f"{s / max(g, 1):.2f}")
        _write_manifest(mpath, manifest, done)

    try:
        if workers == 1 or len(todo) <= 1:
            for j, first, n in todo:
                finished(j, run_shard(str(out), j, first, n, seed, cfg))
        else:
            import multiprocessing as mp

            os.environ.setdefault("OMP_NUM_THREADS", "1")  # one BLAS thread per worker process
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
                futs = {ex.submit(run_shard, str(out), j, first, n, seed, cfg): j for j, first, n in todo}
                for fut in as_completed(futs):
                    finished(futs[fut], fut.result())
    finally:
        bar.close()
    manifest = _write_manifest(mpath, manifest, done)
    manifest["run"] = {"new_grasps": new_grasps, "seconds": round(time.perf_counter() - t0, 1), "workers": workers}
    return manifest


def _write_manifest(path: Path, manifest: dict, done: dict) -> dict:
    manifest["shards"] = {shard_name(j): done[j] for j in sorted(done)}
    manifest["totals"] = {k: sum(c[k] for c in done.values()) for k in ("scenes", "grasps", "successes")}
    atomic_write_text(path, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


def info(root: str | os.PathLike) -> str:
    """A short summary of a dataset: totals, success ratio, reasons, shard sizes."""
    root = Path(root)
    m = json.loads((root / MANIFEST).read_text())
    reasons = np.zeros(len(REASONS), dtype=np.int64)
    sizes = []
    val = set((m.get("split") or {}).get("val_objects") or [])
    mined = {"train": np.zeros(len(Outcome), np.int64), "val": np.zeros(len(Outcome), np.int64)}
    code = SOURCES.index("on_policy")
    for name in m["shards"]:
        a = read_shard(root / name)
        reasons += np.bincount(a["reason"], minlength=len(REASONS))
        sizes.append((root / name).stat().st_size)
        off = a["grasp_offsets"]
        for i, target in enumerate(a["target_name"].tolist()):
            sl = slice(int(off[i]), int(off[i + 1]))
            on = a["source"][sl] == code
            if on.any():
                mined["val" if target in val else "train"] += np.bincount(a["outcome"][sl][on], minlength=len(Outcome))
    t = m["totals"]
    lines = [f"{root}: {t['scenes']} of {m['scenes']} scenes, {t['grasps']} grasps, success ratio "
             f"{t['successes'] / max(t['grasps'], 1):.3f} ({m['object_set']}, version {m['package_version']})",
             "reasons: " + ", ".join(f"{r} {int(c)}" for r, c in zip(REASONS, reasons)),
             f"shards: {len(sizes)}, median {np.median(sizes) / 1e6:.2f} MB, total {sum(sizes) / 1e6:.1f} MB" if sizes else "shards: 0",
             "made by: " + (", ".join(m["code_revisions"]) if m.get("code_revisions") else "unrecorded (made before datasets recorded their code revision)")]
    for split, c in mined.items():  # the mined rows: what the policy of each round would have executed
        if c.sum():
            lines.append(f"on-policy rows, {split} objects: {int(c.sum())}: " + ", ".join(
                f"{o.value} {int(n)} ({n / c.sum():.1%})" for o, n in zip(Outcome, c)))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``activegrasp data generate|info``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="activegrasp data", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="make or complete a dataset")
    g.add_argument("--out", required=True, help="dataset directory (created; reused to resume)")
    g.add_argument("--scenes", type=int, required=True, help="number of scenes")
    g.add_argument("--workers", type=int, default=1, help="worker processes (results do not depend on it)")
    g.add_argument("--seed", type=int, default=0, help="dataset seed")
    g.add_argument("--object-set", default="training", choices=["training", "shapes", "ycb", "procedural", "primitives"],
                   help="'training' (procedural + primitives), 'shapes' (primitives shaped like the YCB objects the "
                        "benchmark drops most) or 'ycb' (the test split)")
    g.add_argument("--scenes-per-shard", type=int, default=8)
    g.add_argument("--mode", default="fast", choices=["fast", "full"], help="labelling executor (see labelling.py)")
    g.add_argument("--antipodal", type=int, default=CandidateConfig.antipodal, help="antipodal candidates per scene")
    g.add_argument("--distractors", type=int, nargs=2, metavar=("MIN", "MAX"), default=DataConfig.distractors,
                   help="objects besides the target, uniform in [MIN, MAX] (at most 9; the benchmark's clutter has 9)")
    g.add_argument("--views", type=int, nargs=2, metavar=("MIN", "MAX"), default=DataConfig.views,
                   help=f"rendered views per scene, uniform in [MIN, MAX] (at most {MAX_VIEWS})")
    g.add_argument("--view-mode", default=DataConfig.view_mode, choices=VIEW_MODES,
                   help="'random': every view around the target; 'protocol': the benchmark's 2 fixed initial views "
                        "first, then random ones (--views counts both; MIN >= 2)")
    g.add_argument("--no-progress", action="store_true")
    i = sub.add_parser("info", help="summarise a dataset")
    i.add_argument("root")
    args = ap.parse_args(argv)
    if args.cmd == "info":
        print(info(args.root))
        return 0
    try:
        cfg = DataConfig(object_set=args.object_set, labels=LabelConfig(mode=args.mode),
                         candidates=CandidateConfig(antipodal=args.antipodal), distractors=tuple(args.distractors),
                         views=tuple(args.views), view_mode=args.view_mode)
    except ValueError as e:
        ap.error(str(e))
    m = generate(args.out, args.scenes, args.seed, args.workers, cfg, args.scenes_per_shard, not args.no_progress)
    t, run = m["totals"], m["run"]
    print(f"{args.out}: {t['scenes']} scenes, {t['grasps']} grasps, success ratio {t['successes'] / max(t['grasps'], 1):.3f}; "
          f"this run labelled {run['new_grasps']} grasps in {run['seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
