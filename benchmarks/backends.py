"""Where trials run: in this process, in spawned worker processes, or in Ray actors.

Each backend takes the (method, trial) units of one run and yields their records as they finish, in finishing
order. A worker that dies (a crash in C code, the OOM killer, a lost Ray node) has its trial recorded as an
error, :func:`crash_record`, and is replaced; no other trial is lost. Every worker is a
:class:`~benchmarks.trial_worker.TrialWorker`.
"""
from __future__ import annotations

import contextlib
import os
from collections import deque
from dataclasses import dataclass
from typing import Any, Iterator

from .methods import Method
from .protocol import Protocol, Trial
from .records import RunContext, error_record, new_record
from .trial_worker import TrialWorker, worker_main

BACKENDS = ("process", "ray")
RAY_INSTALL_HINT = 'pip install "activegrasp[ray]"  (or: pip install "ray>=2.9,<3")'
Unit = tuple[Method, Trial]


@dataclass(frozen=True)
class WorkerSetup:
    """What every worker of a run is built from (sent once to each process or actor)."""

    protocol: Protocol
    digest: str
    num_trials: int
    threads: int | None
    scenes: dict
    """scene file -> its contents."""
    context: RunContext
    """The shared record fields, for the records of crashed workers."""
    keep_views: Any = False
    """True or a :class:`~benchmarks.trial_drawing.ThumbnailStyle`: workers draw each trial's thumbnails and send
    them with its record (:mod:`benchmarks.kept_views`)."""

    def args(self) -> tuple:
        return self.protocol, self.digest, self.num_trials, self.threads, self.scenes, self.keep_views


def crash_record(unit: Unit, setup: WorkerSetup, why: str) -> dict:
    """The record of a trial whose worker died while running it."""
    method, trial = unit
    rec = new_record(setup.context, method, trial, method.view_budget(setup.protocol.view_budget))
    error_record(rec, why, "worker", why)
    rec.update(timings={}, wall_s=None)
    return rec


def run_inline(units: list[Unit], setup: WorkerSetup) -> Iterator[dict]:
    worker = TrialWorker(*setup.args())
    try:
        for method, trial in units:
            yield worker.run(method, trial)
    finally:
        worker.close()


def run_processes(units: list[Unit], setup: WorkerSetup, workers: int) -> Iterator[dict]:
    """Spawned worker processes, one trial in flight per worker; a worker that dies has its trial recorded as
    an error and is replaced."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    mpc = mp.get_context("spawn")
    todo: deque[Unit] = deque(units)
    slots: list[dict] = []

    def start() -> dict:
        parent, child = mpc.Pipe()
        proc = mpc.Process(target=worker_main, args=(child, *setup.args()), daemon=True,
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
                yield crash_record(unit, setup, f"WorkerDied: the worker process exited (code {code}) during "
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
    """The Ray actor: one TrialWorker per actor (made a remote class in :func:`run_ray`)."""

    def __init__(self, protocol: Protocol, digest: str, num_trials: int, threads: int | None, scenes: dict,
                 keep_views: Any = False):
        self.worker = TrialWorker(protocol, digest, num_trials, threads, scenes, keep_views)

    def run(self, method: dict, trial: dict) -> dict:
        return self.worker.run(method, trial)


@contextlib.contextmanager
def _local_worker_niceness(value: str | None):
    """A local Ray instance started here runs its workers at ``value`` (Ray's default, 15, starves the trials on a
    machine doing other work, several times slower than niceness 0). ``RAY_worker_niceness``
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


def run_ray(units: list[Unit], setup: WorkerSetup, workers: int | None, address: str | None) -> Iterator[dict]:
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
    args = setup.args()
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
                    yield crash_record(unit, setup, f"WorkerDied: the Ray actor died during the trial ({e})")
                    actors[i] = actor_cls.remote(*args)
    finally:
        for a in actors:
            with contextlib.suppress(Exception):
                ray.kill(a)
        if started:
            ray.shutdown()
