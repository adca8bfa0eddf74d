"""The benchmark runner: every (method, trial) of a protocol, resumable, over worker processes or a Ray cluster.

    activegrasp bench run --protocol quick --methods random+antipodal --out results/
    activegrasp bench run --protocol paper400 --methods random+ebm fisherrf+ebm --out results/ --workers 2
    activegrasp bench run --protocol paper400 --methods activegrasp+ebm --out results/ --backend ray --address auto

Each finished trial is one JSON line appended to ``<out>/<protocol>.jsonl`` and flushed (and fsynced): a
killed run, started again with the same arguments, reads the (method, trial) keys already there back, drops
a partly written last line, and runs only the rest, so no trial is lost or run twice. A trial that raises is
recorded with outcome ``"error"`` and its traceback, and the run goes on. Workers are processes started with
the ``spawn`` context (``--workers N``, default 1; ``--workers 0`` runs trials in this process); each builds
its envs and policies once and reuses them. ``--backend ray`` spreads the same work over Ray actors (the
optional extra: ``pip install "activegrasp[ray]"``). The record's fields and the whole workflow are in
``docs/benchmark.md``.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import sys
import time
import traceback
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .host import describe, host_facts, record_bits_key
from .methods import Method, parse_methods
from .protocol import Protocol, ProtocolError, Trial, load_protocol, protocol_hash, trial_hashes, trial_list

BACKENDS = ("process", "ray")
WALL_KEYS = ("timings", "wall_s")
"""Record fields that hold wall-clock measurements: everything else is deterministic."""
RAY_INSTALL_HINT = 'pip install "activegrasp[ray]"  (or: pip install "ray>=2.9,<3")'


class RunError(RuntimeError):
    """A run that cannot start (results file of another protocol or version, locked file, bad arguments)."""


def package_version() -> str:
    """The version of the project that makes the records."""
    from activegrasp_env import __version__

    return str(__version__)


# ----------------------------------------------------------------------------------------------- JSON safety
def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars and arrays, tuples and paths turned into plain JSON values (NaN/inf -> None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    return repr(x)


# --------------------------------------------------------------------------------------------------- worker side
class TrialWorker:
    """Runs trials of one protocol; envs (one per distinct setting) and each method's policies are built on
    first use and reused. :meth:`run` never raises (an Exception becomes an ``"error"`` record)."""

    def __init__(self, protocol: Protocol, protocol_digest: str, num_trials: int, threads: int | None = 1,
                 scenes: dict[str, dict] | None = None):
        self.protocol = protocol
        self.scenes = dict(scenes or {})
        """scene file -> its contents, read by the runner (so a remote worker needs no copy of the scene files)."""
        self.digest = protocol_digest
        self.num_trials = num_trials
        self._envs: dict[tuple, Any] = {}
        self._methods: dict[str, tuple[Any, Any]] = {}
        self.version = package_version()
        self._old_threads = None
        if threads:
            import torch

            self._old_threads = torch.get_num_threads()
            torch.set_num_threads(int(threads))
        self.host = host_facts()
        """The facts of the host that runs the trials (:mod:`benchmarks.host`), copied into every record."""

    def _env(self, method: Method):
        import gymnasium as gym

        import activegrasp_env  # noqa: F401  (registers the envs)

        kwargs = self.protocol.env_kwargs(view_budget=method.view_budget(self.protocol.view_budget))
        key = tuple(sorted((k, repr(v)) for k, v in kwargs.items()))
        if key not in self._envs:
            env_id = "ActiveGrasp-YCB-v0" if kwargs["object_set"] == "ycb" else "ActiveGrasp-Procedural-v0"
            kwargs.pop("object_set")
            self._envs[key] = gym.make(env_id, max_episode_steps=max(129, kwargs["view_budget"] + 1),
                                       disable_env_checker=True, **kwargs)
        return key, self._envs[key]

    def _policies(self, method: Method):
        from .methods import build

        if method.name not in self._methods:
            self._methods[method.name] = build(method)
        return self._methods[method.name]

    def close(self) -> None:
        for env in self._envs.values():
            with contextlib.suppress(Exception):
                env.close()
        self._envs.clear()
        if self._old_threads is not None:  # matters when trials ran in the caller's process (workers=0)
            import torch

            torch.set_num_threads(self._old_threads)

    def run(self, method: Method | dict, trial: Trial | dict) -> dict:
        """One trial of one method -> its JSON-safe record."""
        from activegrasp_env.observation import views_from_observation

        method = method if isinstance(method, Method) else Method(**method)
        trial = trial if isinstance(trial, Trial) else Trial(**trial)
        t_start = time.perf_counter()
        p = self.protocol
        rec: dict[str, Any] = {
            "protocol": p.name, "protocol_hash": self.digest, "protocol_trials": self.num_trials,
            "method": method.name, "selector": method.selector, "grasp_policy": method.grasp,
            "trial": trial.index, "scene": trial.scene, "scene_seed": trial.scene_seed, "target": trial.target,
            "target_name": trial.target_name, "repeat": trial.repeat, "seed": trial.seed,
            "view_budget": method.view_budget(p.view_budget),
            "outcome": None, "reason": "", "executed_index": -1, "p_success": None,
            "views": [], "view_rejections": [], "views_taken": 0, "num_reachable_candidates": None,
            "camera_path_length": 0.0, "sim_time": 0.0, "lift_height": 0.0,
            "version": self.version, "renderer": p.renderer, "host_facts": self.host,
            "error_stage": None, "traceback": None,
        }
        timings: dict[str, Any] = {"setup": 0.0, "reset": None, "select": [], "view_step": [],
                                   "grasp_decision": None, "grasp_execution": None}
        stage, env_key = "setup", None
        try:
            t = time.perf_counter()
            env_key, env = self._env(method)
            selector, policy = self._policies(method)
            timings["setup"] = time.perf_counter() - t

            stage = "reset"
            t = time.perf_counter()
            selector.reset(trial.seed)
            scene = self.scenes.get(trial.scene_file, trial.scene_file)
            obs, info = env.reset(seed=trial.seed, options={"scene": scene, "target": trial.target})
            timings["reset"] = time.perf_counter() - t
            if info["target_name"] != trial.target_name:
                raise RuntimeError(f"scene {trial.scene_file} has {info['target_name']!r} at index {trial.target}, the "
                                   f"protocol expected {trial.target_name!r} (scene file changed?)")
            rec["num_reachable_candidates"] = int(info["num_reachable_candidates"])
            rec["renderer"] = env.unwrapped.world_config.camera.renderer

            while int(obs["views_left"]) > 0 and np.asarray(obs["candidate_mask"]).any():
                stage = "select"
                t = time.perf_counter()
                idx = int(selector.select(obs))
                timings["select"].append(time.perf_counter() - t)
                stage = "view_step"
                t = time.perf_counter()
                obs, _, terminated, _, step = env.step((0, idx))
                timings["view_step"].append(time.perf_counter() - t)
                rec["views"].append(idx)
                if not step.get("view_taken"):
                    rec["view_rejections"].append([idx, str(step.get("view_rejected", ""))])
                if terminated:  # not reached while views are left; kept for user envs
                    break

            stage = "grasp_decision"
            t = time.perf_counter()
            rows, prob = policy.predict(views_from_observation(obs), max_grasps=env.unwrapped.max_grasps, seed=trial.seed)
            timings["grasp_decision"] = time.perf_counter() - t

            stage = "grasp_execution"
            t = time.perf_counter()
            _, _, _, _, end = env.step((1, np.asarray(rows, dtype=np.float64)))
            timings["grasp_execution"] = time.perf_counter() - t

            k = int(end["executed_index"])
            prob = np.asarray(prob, dtype=np.float64).reshape(-1)
            rec.update(outcome=end["outcome"], reason=end["outcome_reason"], executed_index=k,
                       p_success=float(prob[k]) if 0 <= k < len(prob) and np.isfinite(prob[k]) else None,
                       views_taken=int(end["views_taken"]), camera_path_length=float(end["camera_path_length"]),
                       sim_time=float(end["sim_time"]), lift_height=float(end["lift_height"]))
        except Exception as e:  # recorded; the run goes on
            rec.update(outcome="error", reason=f"{type(e).__name__}: {e}".splitlines()[0][:500], error_stage=stage,
                       traceback=traceback.format_exc())
            self._forget(env_key, method)
        timings = {k: (round(v, 4) if isinstance(v, float) else [round(x, 4) for x in v] if isinstance(v, list) else v)
                   for k, v in timings.items()}
        rec["timings"] = timings
        rec["wall_s"] = round(time.perf_counter() - t_start, 4)
        return jsonable(rec)

    def _forget(self, env_key, method: Method) -> None:
        """After an error: rebuild the env and the method's policies before their next trial."""
        env = self._envs.pop(env_key, None) if env_key is not None else None
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()
        self._methods.pop(method.name, None)


def _worker_main(conn, protocol: Protocol, digest: str, num_trials: int, threads: int | None,
                 scenes: dict[str, dict]) -> None:
    """A worker process: trials in, records out, until told to stop or the parent goes away."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    worker = TrialWorker(protocol, digest, num_trials, threads, scenes)
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return
            if msg is None:
                return
            method, trial = msg
            try:
                conn.send(worker.run(method, trial))
            except (BrokenPipeError, OSError):
                return
    finally:
        worker.close()


# ---------------------------------------------------------------------------------------------------- backends
Unit = tuple[Method, Trial]


def _crash_record(unit: Unit, base: dict, why: str) -> dict:
    method, trial = unit
    rec = dict(base)
    rec.update({"method": method.name, "selector": method.selector, "grasp_policy": method.grasp, "trial": trial.index,
                "scene": trial.scene, "scene_seed": trial.scene_seed, "target": trial.target,
                "target_name": trial.target_name, "repeat": trial.repeat, "seed": trial.seed,
                "outcome": "error", "reason": why, "error_stage": "worker", "traceback": why,
                "timings": {}, "wall_s": None})
    return rec


def _worker_args(ctx: dict) -> tuple:
    return ctx["protocol"], ctx["digest"], ctx["num_trials"], ctx["threads"], ctx["scenes"]


def _run_inline(units: list[Unit], ctx: dict) -> Iterator[dict]:
    worker = TrialWorker(*_worker_args(ctx))
    try:
        for method, trial in units:
            yield worker.run(method, trial)
    finally:
        worker.close()


def _run_processes(units: list[Unit], ctx: dict, workers: int) -> Iterator[dict]:
    """Spawned worker processes, one trial in flight per worker; a worker that dies has its trial recorded as
    an error and is replaced."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    mpc = mp.get_context("spawn")
    todo: deque[Unit] = deque(units)
    slots: list[dict] = []

    def start() -> dict:
        parent, child = mpc.Pipe()
        proc = mpc.Process(target=_worker_main, args=(child, *_worker_args(ctx)), daemon=True,
                           name="activegrasp-bench-worker")
        proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "unit": None}

    try:
        slots = [start() for _ in range(max(1, min(workers, len(units))))]
        while todo or any(s["unit"] is not None for s in slots):
            for s in slots:
                if s["unit"] is None and todo:
                    s["unit"] = todo.popleft()
                    m, t = s["unit"]
                    s["conn"].send((m.to_dict(), t.to_dict()))
            busy = [s for s in slots if s["unit"] is not None]
            ready = wait([s["conn"] for s in busy] + [s["proc"].sentinel for s in busy])
            for i, s in enumerate(slots):
                if s["unit"] is None or (s["conn"] not in ready and s["proc"].sentinel not in ready):
                    continue
                rec = None
                with contextlib.suppress(EOFError, OSError):
                    if s["conn"].poll():
                        rec = s["conn"].recv()
                if rec is not None:
                    s["unit"] = None
                    yield rec
                    continue
                s["proc"].join(timeout=5)
                code = s["proc"].exitcode
                unit, s["unit"] = s["unit"], None
                yield _crash_record(unit, ctx["base"], f"WorkerDied: the worker process exited (code {code}) during "
                                                       "the trial; a fresh worker takes the next trials")
                with contextlib.suppress(Exception):
                    s["conn"].close()
                slots[i] = start()
    finally:
        for s in slots:
            with contextlib.suppress(Exception):
                s["conn"].send(None)
        for s in slots:
            s["proc"].join(timeout=10)
            if s["proc"].is_alive():
                s["proc"].terminate()
                s["proc"].join(timeout=5)


def import_ray():
    """The ``ray`` module, or an ImportError saying how to install the extra."""
    try:
        import ray
    except ImportError as e:
        raise ImportError(f"--backend ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from e
    return ray


class _RayWorker:
    """The Ray actor: one TrialWorker per actor (made a remote class in :func:`_run_ray`)."""

    def __init__(self, protocol: Protocol, digest: str, num_trials: int, threads: int | None, scenes: dict):
        self.worker = TrialWorker(protocol, digest, num_trials, threads, scenes)

    def run(self, method: dict, trial: dict) -> dict:
        return self.worker.run(method, trial)


@contextlib.contextmanager
def _local_worker_niceness(value: str | None):
    """A local Ray instance started here runs its workers at ``value`` (Ray's default, 15, starves the trials on a
    machine doing other work: 137 s against 26 s for 2 quick trials on 2 busy cores). ``RAY_worker_niceness``
    set by the user wins; None (a cluster address) changes nothing."""
    key = "RAY_worker_niceness"
    if value is None or key in os.environ:
        yield
        return
    os.environ[key] = value
    try:
        yield
    finally:
        os.environ.pop(key, None)


def _run_ray(units: list[Unit], ctx: dict, workers: int | None, address: str | None) -> Iterator[dict]:
    """Ray actors (one CPU each), one trial in flight per actor; an actor that dies has its trial recorded as an
    error and is replaced. Uses a Ray already initialised in this process, else ``ray.init(address=...)`` (a
    local instance without ``--address``)."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"address": address} if address else {"num_cpus": workers or 1}
        with _local_worker_niceness(None if address else "0"):
            ray.init(include_dashboard=False, logging_level="WARNING", **kw)
        started = True
    n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    n = max(1, min(n, len(units)))
    actor_cls = ray.remote(num_cpus=1, max_restarts=0)(_RayWorker)
    args = _worker_args(ctx)
    actors = [actor_cls.remote(*args) for _ in range(n)]
    todo: deque[Unit] = deque(units)
    flight: dict[Any, tuple[int, Unit]] = {}
    try:
        while todo or flight:
            busy = {i for i, _ in flight.values()}
            for i in range(n):
                if i not in busy and todo:
                    unit = todo.popleft()
                    flight[actors[i].run.remote(unit[0].to_dict(), unit[1].to_dict())] = (i, unit)
            done, _ = ray.wait(list(flight), num_returns=1)
            for ref in done:
                i, unit = flight.pop(ref)
                try:
                    yield ray.get(ref)
                except ray.exceptions.RayActorError as e:
                    yield _crash_record(unit, ctx["base"], f"WorkerDied: the Ray actor died during the trial ({e})")
                    actors[i] = actor_cls.remote(*args)
    finally:
        for a in actors:
            with contextlib.suppress(Exception):
                ray.kill(a)
        if started:
            ray.shutdown()


# -------------------------------------------------------------------------------------------------- results file
class ResultsFile:
    """``<out>/<protocol>.jsonl``, locked for one run at a time: read back (a partly written last line is cut
    off), checked against the run, appended one flushed line per trial."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.path.with_name(self.path.name + ".lock"), "a")
        try:
            import fcntl

            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # not on POSIX: no lock
            pass
        except OSError:
            self._lock.close()
            raise RunError(f"{self.path} is being written by another run (its lock {self._lock.name} is held)") from None
        self.dropped_bytes = 0
        self.records = self._read_and_repair()
        self._fh = open(self.path, "a", encoding="utf-8")

    def _read_and_repair(self) -> list[dict]:
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):  # a partly written last line (the run was killed while writing it)
            self.dropped_bytes = len(data) - end
            with open(self.path, "r+b") as f:
                f.truncate(end)
            data = data[:end]
        records = []
        for n, line in enumerate(data.decode("utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise RunError(f"{self.path}:{n} is not a JSON record ({e}); fix or remove that line") from None
        return records

    def append(self, rec: dict) -> None:
        self._fh.write(json.dumps(rec, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()
        self._lock.close()

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -------------------------------------------------------------------------------------------------------- run
@dataclass
class RunSummary:
    path: Path
    records: list[dict]
    """Every record of the file after the run (earlier sittings included)."""
    ran: int
    """Trials run in this sitting."""
    skipped: int
    """(method, trial) pairs already in the file."""
    wall_s: float
    workers: int
    backend: str
    reused: int = 0
    """Trials whose records were taken from another protocol's results (``reuse``), not run."""

    @property
    def trials_per_hour(self) -> float:
        return self.ran / self.wall_s * 3600 if self.wall_s > 0 else float("nan")


def latest_records(records: Iterable[dict]) -> dict[tuple[str, int], dict]:
    """(method, trial) -> its last record (a retried error is replaced by the retry)."""
    out: dict[tuple[str, int], dict] = {}
    for r in records:
        out[(r["method"], int(r["trial"]))] = r
    return out


def reusable_records(sources: Iterable[str | os.PathLike], version: str) -> dict[tuple[str, str], dict]:
    """(method, trial fingerprint) -> record, from other results files (or folders of them) of this package
    version; errors are left out. Records written before fingerprints were stored get theirs from the shipped
    protocol of their name, provided its hash still matches theirs (the protocol file is unchanged)."""
    files: list[Path] = []
    for src in sources:
        p = Path(src)
        if p.is_dir():
            files += sorted(f for f in p.glob("*.jsonl") if not f.name.endswith(".runs.jsonl"))
        elif p.is_file():
            files.append(p)
        else:
            raise RunError(f"--reuse {src}: no such results file or folder")
    found: dict[tuple[str, str], dict] = {}
    hashes: dict[tuple[str, str], list[str] | None] = {}
    for f in files:
        records = []
        for line in f.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                records.append(json.loads(line))  # a partly written last line is skipped
        for r in latest_records(records).values():
            if r.get("version") != version or r.get("outcome") in (None, "error"):
                continue
            fp = r.get("trial_hash")
            if fp is None:
                key = (str(r.get("protocol")), str(r.get("protocol_hash")))
                if key not in hashes:
                    try:
                        proto = load_protocol(key[0])
                        trials = trial_list(proto)
                        hashes[key] = trial_hashes(proto, trials) if protocol_hash(proto, trials) == key[1] else None
                    except ProtocolError:
                        hashes[key] = None
                fps = hashes[key]
                fp = fps[int(r["trial"])] if fps is not None and 0 <= int(r["trial"]) < len(fps) else None
            if fp is not None:
                found.setdefault((r["method"], fp), r)
    return found


def run(protocol: str | os.PathLike | Protocol, methods: list[str], out: str | os.PathLike, workers: int = 1,
        backend: str = "process", address: str | None = None, threads: int | None = 1, progress: bool = True,
        retry_errors: bool = False, limit: int | None = None,
        reuse: Iterable[str | os.PathLike] | None = None, reuse_across_hosts: bool = False) -> RunSummary:
    """Run every (method, trial) of ``protocol`` not yet in ``<out>/<protocol>.jsonl``; returns a summary.

    ``workers``: processes (or Ray actors); 0 runs in this process (process backend only). ``threads``: torch
    threads per worker (1 by default: the same arithmetic whatever the number of workers). ``retry_errors``
    runs again the trials recorded as errors (the new record supersedes the old). ``limit`` caps the trials run
    in this sitting. ``reuse``: other results files or folders; a missing (method, trial) whose trial another
    protocol shares (same env settings, scene file, target and seed: :func:`~benchmarks.protocol.trial_hashes`)
    and which was recorded there by this package version is copied from there instead of run, marked
    ``reused_from`` (runs are deterministic on one host, so running it again there would give the same record up
    to wall times). Only records of a bit-compatible host (same :func:`benchmarks.host.bits_key`) are copied;
    ``reuse_across_hosts`` copies the others too (their ``host_facts`` say where they came from). Resuming a
    results file written on another host is allowed (every record keeps its own host facts) and warned about.
    """
    if backend not in BACKENDS:
        raise RunError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        import_ray()  # fail before any work
    if workers is not None and workers < 0:
        raise RunError(f"workers must be >= 0, got {workers}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 0):
        raise RunError(f"limit must be None or an integer >= 0, got {limit!r}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise RunError(f"threads must be None or an integer >= 1, got {threads!r}")
    proto = load_protocol(protocol)
    specs = parse_methods(list(methods))
    trials = trial_list(proto)
    digest = protocol_hash(proto, trials)
    fingerprints = trial_hashes(proto, trials)
    version = package_version()
    donors = reusable_records(reuse, version) if reuse else {}
    here = host_facts_for(threads)
    if donors and not reuse_across_hosts:
        kept = {k: r for k, r in donors.items() if record_bits_key(r) == here["bits_key"]}
        if len(kept) < len(donors):
            print(f"--reuse: {len(donors) - len(kept)} of {len(donors)} reusable records come from another host "
                  f"or an unrecorded one, not bit-compatible with this one ({describe(here)}); their trials run "
                  "here instead (--reuse-across-hosts copies them anyway)", file=sys.stderr)
        donors = kept
    path = Path(out) / f"{proto.name}.jsonl"
    t0 = time.perf_counter()
    with ResultsFile(path) as results:
        if results.dropped_bytes:
            print(f"{path}: dropped a partly written last line ({results.dropped_bytes} bytes); that trial runs again",
                  file=sys.stderr)
        for r in results.records:
            if r.get("protocol_hash") != digest or r.get("version") != version or r.get("protocol") != proto.name:
                raise RunError(
                    f"{path} holds records of protocol {r.get('protocol')!r} (hash {r.get('protocol_hash')}, version "
                    f"{r.get('version')}); this run is {proto.name!r} (hash {digest}, version {version}). Results of "
                    "different protocol contents or package versions are never mixed: use another --out")
        latest = latest_records(results.records)
        _warn_other_hosts(path, latest.values(), here)
        done = {k for k, r in latest.items() if not (retry_errors and r.get("outcome") == "error")}
        units = [(m, t) for t in trials for m in specs if (m.name, t.index) not in done]
        skipped = len(trials) * len(specs) - len(units)
        reused = 0
        if donors:
            left = []
            for m, t in units:
                src = donors.get((m.name, fingerprints[t.index]))
                if src is None or src.get("protocol_hash") == digest:
                    left.append((m, t))
                    continue
                rec = {**src, "protocol": proto.name, "protocol_hash": digest, "protocol_trials": len(trials),
                       "trial": t.index, "repeat": t.repeat, "trial_hash": fingerprints[t.index],
                       "reused_from": {"protocol": src["protocol"], "protocol_hash": src["protocol_hash"],
                                       "trial": src["trial"]}}
                results.append(rec)
                latest[(m.name, t.index)] = rec
                reused += 1
            units = left
        if limit is not None:
            units = units[:limit]
        base = {"protocol": proto.name, "protocol_hash": digest, "protocol_trials": len(trials), "version": version,
                "host_facts": here,
                "renderer": proto.renderer, "view_budget": None, "executed_index": -1, "p_success": None, "views": [],
                "view_rejections": [], "views_taken": 0, "num_reachable_candidates": None, "camera_path_length": 0.0,
                "sim_time": 0.0, "lift_height": 0.0}
        scenes = {f: json.loads(Path(f).read_text()) for f in dict.fromkeys(t.scene_file for _, t in units)}
        ctx = {"protocol": proto, "digest": digest, "num_trials": len(trials), "threads": threads, "base": base,
               "scenes": scenes}
        n_workers = workers if workers is not None else 1
        if backend == "ray":
            stream = _run_ray(units, ctx, workers, address)
        elif n_workers == 0:
            stream = _run_inline(units, ctx)
        else:
            stream = _run_processes(units, ctx, n_workers)
        tally = _Tally([m.name for m in specs], latest.values())
        bar = _progress_bar(len(trials) * len(specs), skipped + reused, proto.name, progress)
        bar.set_postfix_str(tally.text(), refresh=False)
        n_used = n_workers if backend == "process" else (workers or 0)
        ran, finished = 0, False
        method_names = [m.name for m in specs]
        sitting = _Sitting(path, proto.name)
        sitting.recover()  # a sitting killed before it could log itself (SIGKILL, end of a login session)

        def entry(interrupted: bool) -> dict:
            return _run_entry(proto.name, method_names, ran, skipped, time.perf_counter() - t0, n_used, backend,
                              threads, reused, interrupted, here)

        try:
            sitting.beat(entry(True))
            for rec in stream:
                rec["trial_hash"] = fingerprints[int(rec["trial"])]
                results.append(rec)
                ran += 1
                sitting.beat(entry(True))
                tally.add(rec)
                bar.update(1)
                bar.set_postfix_str(tally.text())
            finished = True
        finally:
            bar.close()
            if hasattr(stream, "close"):
                stream.close()
            wall = time.perf_counter() - t0
            # Logged also when the sitting is interrupted (Ctrl-C), so its trials keep their wall time; a sitting
            # killed outright is logged by the next one from its heartbeat (``_Sitting``).
            sitting.log(_run_entry(proto.name, method_names, ran, skipped, wall, n_used, backend, threads, reused,
                                   interrupted=not finished, host=here))
    return RunSummary(path, _read_all(path), ran, skipped, wall, n_used, backend, reused)


def host_facts_for(threads: int | None) -> dict:
    """This host's facts as a worker with ``threads`` torch threads will record them (the parent may run with
    another thread count)."""
    import torch

    old = torch.get_num_threads()
    if threads:
        torch.set_num_threads(int(threads))
    try:
        return host_facts()
    finally:
        torch.set_num_threads(old)


def _warn_other_hosts(path: Path, records: Iterable[dict], here: dict) -> None:
    """Resuming on another host mixes hosts in one table: allowed (each record keeps its facts), but said."""
    other: dict[str | None, int] = {}
    for r in records:
        key = record_bits_key(r)
        if key != here["bits_key"]:
            other[key] = other.get(key, 0) + 1
    if other:
        n = sum(other.values())
        print(f"{path}: {n} record(s) already there come from {len(other)} other or unrecorded host(s), not "
              f"bit-compatible with this one ({describe(here)}); the new trials run here and the table will mix "
              "hosts (the report lists them)", file=sys.stderr)


def _read_all(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _run_entry(protocol: str, methods: list[str], ran: int, skipped: int, wall: float, workers, backend: str,
               threads, reused: int = 0, interrupted: bool = False, host: dict | None = None) -> dict:
    """A sitting's line of ``<out>/<protocol>.runs.jsonl``: how long it took, on which machine."""
    entry = {"protocol": protocol, "methods": methods, "ran": ran, "skipped": skipped, "reused": reused,
             "wall_s": round(wall, 2),
             "trials_per_hour": round(ran / wall * 3600, 1) if wall > 0 and ran else None, "workers": workers,
             "backend": backend, "threads": threads, "host": platform.node(), "cpus": os.cpu_count(),
             "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "version": package_version(), "host_facts": host}
    if interrupted:
        entry["interrupted"] = True
    return entry


class _Sitting:
    """One line per sitting in ``<out>/<protocol>.runs.jsonl``, and a heartbeat for sittings that are killed.

    While a sitting runs, ``<protocol>.sitting.json`` holds the line it would log if it stopped now (rewritten
    atomically after each trial). A normal or interrupted (Ctrl-C) end logs the line and removes the heartbeat;
    a SIGKILL leaves it behind, and the next sitting on the same results file (which holds its lock, so no other
    run is writing) logs it as interrupted, up to its last finished trial."""

    def __init__(self, results_path: Path, protocol: str):
        self.runs = results_path.with_name(f"{protocol}.runs.jsonl")
        self.heartbeat = results_path.with_name(f"{protocol}.sitting.json")

    def recover(self) -> None:
        if not self.heartbeat.exists():
            return
        try:
            entry = json.loads(self.heartbeat.read_text())
        except (OSError, ValueError):
            entry = None  # unreadable (killed mid-write cannot happen with the rename, but a disk can fill)
        if isinstance(entry, dict):
            self._append({**entry, "interrupted": True, "recovered": True})
        self.heartbeat.unlink(missing_ok=True)

    def beat(self, entry: dict) -> None:
        tmp = self.heartbeat.with_name(self.heartbeat.name + ".tmp")
        tmp.write_text(json.dumps(entry))
        os.replace(tmp, self.heartbeat)

    def log(self, entry: dict) -> None:
        self._append(entry)
        self.heartbeat.unlink(missing_ok=True)

    def _append(self, entry: dict) -> None:
        with open(self.runs, "a") as f:
            f.write(json.dumps(entry) + "\n")


class _Tally:
    """Running success counts per method, for the progress bar."""

    def __init__(self, methods: list[str], records: Iterable[dict]):
        self.counts = {m: [0, 0] for m in methods}
        for r in records:
            self.add(r)

    def add(self, r: dict) -> None:
        c = self.counts.get(r["method"])
        if c is not None and r.get("outcome") != "error":
            c[0] += r.get("outcome") == "success"
            c[1] += 1

    def text(self) -> str:
        return " | ".join(f"{m} SR {k}/{n}" + (f" {k / n:.0%}" if n else "") for m, (k, n) in self.counts.items())


def _progress_bar(total: int, initial: int, name: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=name, unit="trial", disable=not enabled, dynamic_ncols=True,
                smoothing=0.1)


# ---------------------------------------------------------------------------------------------------------- CLI
def _count(low: int, what: str):
    """An argparse type: an integer >= ``low``, else an error that says so."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be an integer >= {low}, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{what} must be an integer >= {low}, got {v}")
        return v
    return parse


def main(argv: list[str] | None = None) -> int:
    """``activegrasp bench run``: run a protocol, then print its table."""
    ap = argparse.ArgumentParser(prog="activegrasp bench run", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", required=True, help="a shipped protocol (quick, paper100, paper400) or a .toml path")
    ap.add_argument("--methods", nargs="+", required=True,
                    help="selector+grasp, e.g. random+antipodal fisherrf+ebm random10+ebm my_pkg.mod:Sel+ebm")
    ap.add_argument("--out", default="results", help="results folder (default: results/)")
    ap.add_argument("--workers", type=_count(0, "--workers"), default=None,
                    help="worker processes (default 1; 0: in this process) or Ray actors (default: the cluster's CPUs)")
    ap.add_argument("--backend", choices=BACKENDS, default="process")
    ap.add_argument("--address", default=None, help="Ray cluster address (e.g. auto or ray://host:10001); "
                                                    "default: a local Ray instance")
    ap.add_argument("--threads", type=_count(1, "--threads"), default=1, help="torch threads per worker (default 1)")
    ap.add_argument("--retry-errors", action="store_true", help="run again the trials recorded as errors")
    ap.add_argument("--limit", type=_count(0, "--limit"), default=None,
                    help="run at most this many trials in this sitting (0: only copy --reuse records)")
    ap.add_argument("--reuse", nargs="+", default=None, metavar="RESULTS",
                    help="results files or folders of other protocols: trials they share with this one (same env "
                         "settings, scene, target and seed), recorded by this package version, are copied instead of "
                         "run, e.g. --reuse results/paper100 for paper400's first repetition; only records made on a "
                         "bit-compatible host are copied")
    ap.add_argument("--reuse-across-hosts", action="store_true",
                    help="with --reuse: copy records made on other hosts too (they keep their host facts)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--no-table", action="store_true", help="do not print the table at the end")
    a = ap.parse_args(argv)
    if a.address and a.backend != "ray":
        ap.error("--address is for --backend ray")
    workers = a.workers if a.workers is not None else (None if a.backend == "ray" and a.address else 1)
    try:
        summary = run(a.protocol, a.methods, a.out, workers=workers, backend=a.backend, address=a.address,
                      threads=a.threads, progress=not a.no_progress, retry_errors=a.retry_errors, limit=a.limit,
                      reuse=a.reuse, reuse_across_hosts=a.reuse_across_hosts)
    except (RunError, ValueError, FileNotFoundError, ImportError) as e:
        print(f"activegrasp bench run: {e}", file=sys.stderr)
        return 2
    rate = f", {summary.trials_per_hour:.0f} trials/hour" if summary.ran else ""
    print(f"{summary.path}: ran {summary.ran} trials in {summary.wall_s:.1f} s wall ({summary.backend}, "
          f"{summary.workers} worker(s){rate}); {summary.skipped} were already done"
          + (f", {summary.reused} copied from --reuse" if summary.reused else ""))
    if not a.no_table:
        from .report import markdown_report

        print(markdown_report(summary.records, methods=a.methods))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
