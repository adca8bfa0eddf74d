"""On-policy hard negatives: label the grasps a policy would execute on a dataset's scenes and write a new dataset,
the input's scenes with those rows added (source ``"on_policy"``).

    activegrasp data mine --data data/grasps/train --out data/grasps/train_r1 --policy ebm-centred --workers 2

The antipodal, perturbed and random candidates of ``data generate`` are what a sampler of the scene's geometry
proposes; the grasps the trained model ranks first are another distribution, and its confident mistakes there
(a Drop at p_S 0.8) are what it most needs to see labelled. Each scene of the input is rebuilt from its
``scene_json`` in a free-hand world (the identical state ``data generate`` labelled in), its views are rendered
again from its ``view_poses``, the policy is asked for its ranked grasps, and its first ``per_scene`` rows are
labelled by the full executor (the benchmark's own sequence, every object free; ``LabelConfig(mode="full")``).

The simulator part is here; the policy comes in as a callable ``propose(views, seed) -> (rows, p_success)``
(ranked rows), so this package never imports a policy. ``activegrasp data mine`` (:mod:`benchmarks.mine_grasps`)
builds one by name. Shard ``j`` of the output holds the scenes of input shard ``j``; finished shards are skipped
on a rerun and the manifest records the round (input, policy, its checkpoint's SHA-256, rows per scene, seed), so
a rerun with other settings is refused. Repeat on the output with a retrained model for the next round.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..files import atomic_write_text
from ..revision import code_revision
from ..types import Outcome
from .labelling import REASONS, LabelConfig, Labeller
from .scene_record import SOURCES
from .shards import read_shard, shard_ok, write_shard

MINED_SOURCE = "on_policy"
"""The ``source`` of a mined row (its code is ``SOURCES.index(MINED_SOURCE)``)."""
MANIFEST = "manifest.json"

Propose = Callable[[Sequence, int], tuple[np.ndarray, np.ndarray]]


def mining_seed(seed: int, scene_index: int) -> int:
    """The policy's seed for scene ``scene_index`` of a round mined with ``seed`` (independent of the workers)."""
    return int(np.random.SeedSequence([int(seed), int(scene_index), 7]).generate_state(1)[0])


def mine_arrays(world, a: dict, propose: Propose, per_scene: int, seed: int,
                labels: LabelConfig = LabelConfig(mode="full")) -> tuple[dict, dict]:
    """Shard arrays ``a`` with each scene's mined rows appended after its own (same per-scene arrays); and counts."""
    from ..scene import Scene

    code = np.int8(SOURCES.index(MINED_SOURCE))
    outcomes = list(Outcome)
    keys = ("grasps", "success", "outcome", "reason", "source")
    pieces = {k: [] for k in keys}
    sizes = []
    counts = {"scenes": 0, "mined": 0, "mined_successes": 0, "mined_drops": 0, "no_grasp": 0, "p_success_sum": 0.0}
    off = a["grasp_offsets"]
    for i in range(len(a["scene_index"])):
        lo, hi = int(off[i]), int(off[i + 1])
        for k in keys:
            pieces[k].append(a[k][lo:hi])
        sizes.append(hi - lo)
        counts["scenes"] += 1
        world.load_scene(Scene.from_dict(json.loads(str(a["scene_json"][i]))))
        views = [world.render(np.asarray(pose, dtype=np.float64)) for pose in a["view_poses"][i][: int(a["num_views"][i])]]
        rows, prob = propose(views, mining_seed(seed, int(a["scene_index"][i])))
        rows, prob = np.asarray(rows, dtype=np.float64).reshape(-1, 8), np.asarray(prob, dtype=np.float64).reshape(-1)
        real = np.isfinite(rows).all(axis=1)
        rows, prob = rows[real][:per_scene], prob[real][:per_scene]
        if not len(rows):
            counts["no_grasp"] += 1
            continue
        got = Labeller(world, labels).label_all(rows)
        pieces["grasps"].append(rows.astype(np.float32))
        pieces["success"].append(np.array([g.success for g in got], dtype=bool))
        pieces["outcome"].append(np.array([outcomes.index(g.outcome) for g in got], dtype=np.int8))
        pieces["reason"].append(np.array([REASONS.index(g.reason) for g in got], dtype=np.int8))
        pieces["source"].append(np.full(len(got), code, dtype=np.int8))
        sizes[-1] += len(got)
        counts["mined"] += len(got)
        counts["mined_successes"] += sum(g.success for g in got)
        counts["mined_drops"] += sum(g.outcome is Outcome.DROP for g in got)
        counts["p_success_sum"] += float(np.nansum(prob))
    out = dict(a)
    for k in keys:
        out[k] = np.concatenate(pieces[k]).astype(a[k].dtype) if pieces[k] else a[k][:0]
    out["grasps"] = out["grasps"].reshape(-1, 8)
    out["grasp_offsets"] = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    return out, counts


def _world(object_set: str):
    from ..config import WorldConfig
    from ..world import World

    return World(WorldConfig(object_set=object_set, gripper="free_hand"))


def mine_shard(src: str, dst: str, object_set: str, propose: Propose, per_scene: int, seed: int) -> dict:
    """Mine one shard file into ``dst``; returns its counts (and seconds)."""
    t0 = time.perf_counter()
    world = _world(object_set)
    try:
        arrays, counts = mine_arrays(world, read_shard(src), propose, per_scene, seed)
    finally:
        world.close()
    write_shard(dst, arrays)
    counts.update(grasps=int(len(arrays["success"])), successes=int(arrays["success"].sum()),
                  seconds=round(time.perf_counter() - t0, 2))
    return counts


def round_settings(src_manifest: dict, src: Path, policy: str, checkpoint_sha256: str | None, per_scene: int,
                   seed: int, scenes: int | None = None) -> dict:
    """What must match for two sittings to write into the same mined dataset."""
    out = {"from": str(src), "from_settings": src_manifest.get("settings"), "policy": policy,
           "checkpoint_sha256": checkpoint_sha256, "per_scene": int(per_scene), "seed": int(seed), "labels": "full"}
    if scenes is not None:
        out["scenes"] = int(scenes)
    return json.loads(json.dumps(out))


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def mine(data: str | os.PathLike, out: str | os.PathLike, make_propose: Callable[[], Propose], policy: str,
         checkpoint: str | None = None, per_scene: int = 8, seed: int = 0, workers: int = 1,
         progress: bool = True, scenes: int | None = None) -> dict:
    """Mine every shard of dataset ``data`` into ``out`` (resumable); returns the output's manifest.

    ``make_propose()`` builds the policy's callable in each process (it is called once per worker). ``scenes``:
    mine only the shards that hold the first ``scenes`` scenes (a whole shard at a time) and copy the others as
    they are, so the output is still the whole dataset (a cheaper round; the manifest records it)."""
    from tqdm import tqdm

    data, out = Path(data), Path(out)
    if per_scene < 1 or workers < 1:
        raise ValueError(f"per_scene and workers must be >= 1, got {per_scene} and {workers}")
    if scenes is not None and (isinstance(scenes, bool) or not isinstance(scenes, int) or scenes < 1):
        raise ValueError(f"scenes must be a whole number >= 1 (or None for all), got {scenes!r}")
    mpath = data / MANIFEST
    if not mpath.is_file():
        raise FileNotFoundError(f"{data} has no {MANIFEST}: make a dataset with activegrasp data generate")
    if data.resolve() == out.resolve():
        raise ValueError(f"--out must differ from --data ({data}): a round writes a new dataset")
    src = json.loads(mpath.read_text())
    if src["totals"]["scenes"] != src["scenes"]:
        raise ValueError(f"{data} is incomplete ({src['totals']['scenes']} of {src['scenes']} scenes): finish it with "
                         "activegrasp data generate first")
    want = round_settings(src, data, policy, file_sha256(checkpoint) if checkpoint else None, per_scene, seed, scenes)
    out.mkdir(parents=True, exist_ok=True)
    opath = out / MANIFEST
    if opath.exists():
        old = json.loads(opath.read_text())
        if old.get("mining", [{}])[-1] != want:
            raise ValueError(f"{out} holds a round mined with other settings (see {opath}); use another --out or the "
                             "same settings to resume")
    names = sorted(src["shards"])
    jobs, done = [], {}
    for name in names:
        a_first = read_shard(data / name)["scene_index"]
        if scenes is not None and int(a_first[0]) >= scenes:  # not mined this round: the shard as it is
            if not ((out / name).exists() and file_sha256(out / name) == file_sha256(data / name)):
                shutil.copyfile(data / name, out / name)
            c = src["shards"][name]
            done[name] = {"scenes": len(a_first), "grasps": int(c["grasps"]), "successes": int(c["successes"]),
                          "mined": int(c.get("mined", 0))}
            continue
        if (out / name).exists() and shard_ok(out / name, int(a_first[0]), len(a_first)):
            a = read_shard(out / name)
            done[name] = {"scenes": len(a_first), "grasps": int(len(a["success"])), "successes": int(a["success"].sum()),
                          "mined": int((a["source"] == SOURCES.index(MINED_SOURCE)).sum())}
        else:
            jobs.append(name)
    for stale in out.glob("shard_*.npz.tmp*"):
        stale.unlink()
    rev = code_revision() or "unknown (not a git checkout)"
    manifest = {k: v for k, v in src.items() if k not in ("shards", "totals", "run")}
    manifest["sources"] = list(SOURCES)
    manifest["mining"] = [*src.get("mining", []), want]
    manifest["code_revisions"] = sorted(set(src.get("code_revisions", [])) | {rev})
    _write(opath, manifest, done)
    bar = tqdm(total=len(names), initial=len(done), desc="shards", unit="shard", disable=not progress, dynamic_ncols=True)
    t0 = time.perf_counter()

    def finished(name: str, counts: dict) -> None:
        done[name] = {k: counts[k] for k in ("scenes", "grasps", "successes", "mined")}
        bar.update(1)
        m = sum(c["mined"] for c in done.values())
        bar.set_postfix(mined=m)
        _write(opath, manifest, done)

    try:
        if workers == 1 or len(jobs) <= 1:
            propose = make_propose()
            for name in jobs:
                finished(name, mine_shard(str(data / name), str(out / name), src["object_set"], propose, per_scene, seed))
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            os.environ.setdefault("OMP_NUM_THREADS", "1")
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                     initializer=_init_worker, initargs=(make_propose,)) as ex:
                futs = {ex.submit(_mine_in_worker, str(data / n), str(out / n), src["object_set"], per_scene, seed): n
                        for n in jobs}
                for fut in as_completed(futs):
                    finished(futs[fut], fut.result())
    finally:
        bar.close()
    manifest = _write(opath, manifest, done)
    manifest["run"] = {"shards": len(jobs), "seconds": round(time.perf_counter() - t0, 1), "workers": workers}
    return manifest


_WORKER_PROPOSE: Propose | None = None


def _init_worker(make_propose) -> None:
    global _WORKER_PROPOSE
    _WORKER_PROPOSE = make_propose()


def _mine_in_worker(src: str, dst: str, object_set: str, per_scene: int, seed: int) -> dict:
    return mine_shard(src, dst, object_set, _WORKER_PROPOSE, per_scene, seed)


def _write(path: Path, manifest: dict, done: dict) -> dict:
    manifest["shards"] = {n: done[n] for n in sorted(done)}
    manifest["totals"] = {k: sum(c[k] for c in done.values()) for k in ("scenes", "grasps", "successes", "mined")}
    atomic_write_text(path, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


__all__ = ["MINED_SOURCE", "mine", "mine_arrays", "mine_shard", "mining_seed"]
