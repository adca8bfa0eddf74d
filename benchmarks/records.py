"""The results format: one JSON record per (method, trial) in ``<out>/<protocol>.jsonl``, one line per sitting in
``<out>/<protocol>.runs.jsonl``. This module is the only one that writes or parses them.

* :func:`new_record` spells out the record's fields once (their meaning: ``docs/benchmark.md``, "Records").
* :func:`read_jsonl` reads a file with the one rule for a torn write: a last line without its newline was being
  written when a run was killed and is left out; any other line that is not a JSON object is an error naming
  the file and line. :class:`ResultsFile` applies the same rule and also cuts the torn bytes off before it
  appends.
* :func:`latest_records` keeps the last record of each (method, trial) (a retried error is superseded).
* :class:`SittingLog` writes the sittings file and the heartbeat that recovers a killed sitting.
"""
from __future__ import annotations

import functools
import json
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from activegrasp_env.files import atomic_write_text

WALL_KEYS = ("timings", "wall_s")
"""Record fields that hold wall-clock measurements: everything else is deterministic on one host."""
RUNS_SUFFIX = ".runs.jsonl"
"""The sittings log beside ``<protocol>.jsonl``."""


class RecordsError(ValueError):
    """A results file that cannot be read: the message names the file and line."""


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


# ------------------------------------------------------------------------------------------------ the schema
@dataclass(frozen=True)
class RunContext:
    """What every record of one run shares."""

    protocol: str
    protocol_hash: str
    protocol_trials: int
    version: str
    renderer: str
    host_facts: dict | None


def new_record(ctx: RunContext, method, trial, view_budget: int | None) -> dict[str, Any]:
    """The record of ``method`` (a :class:`~benchmarks.methods.Method`) on ``trial`` (a
    :class:`~benchmarks.protocol.Trial`) before it runs: every field, in the file's order, with its "nothing yet"
    value. The trial worker fills in the outcome; a crashed worker's record keeps these values."""
    return {
        "protocol": ctx.protocol, "protocol_hash": ctx.protocol_hash, "protocol_trials": ctx.protocol_trials,
        "method": method.name, "selector": method.selector, "grasp_policy": method.grasp,
        "trial": trial.index, "scene": trial.scene, "scene_seed": trial.scene_seed, "target": trial.target,
        "target_name": trial.target_name, "repeat": trial.repeat, "seed": trial.seed,
        "view_budget": view_budget, "grasp_model_sha256": None, "selector_model_sha256": None,
        "outcome": None, "reason": "", "executed_index": -1, "p_success": None,
        "views": [], "view_rejections": [], "views_taken": 0, "num_reachable_candidates": None,
        "camera_path_length": 0.0, "sim_time": 0.0, "lift_height": 0.0,
        "version": ctx.version, "renderer": ctx.renderer, "host_facts": ctx.host_facts,
        "error_stage": None, "traceback": None,
    }


def error_record(rec: dict, reason: str, stage: str, trace: str | None) -> dict:
    """``rec`` marked as an error of ``stage`` (the first line of ``reason``, at most 500 characters)."""
    rec.update(outcome="error", reason=reason.splitlines()[0][:500] if reason else "", error_stage=stage,
               traceback=trace)
    return rec


# ------------------------------------------------------------------------------------------------------ reading
def read_jsonl(path: str | os.PathLike) -> list[dict]:
    """The records of one JSONL file. A last line without its newline (a torn write) is left out; any other line
    that is not a JSON object raises :class:`RecordsError` with the file and line number."""
    return _parse(Path(path), Path(path).read_bytes())[0]


def read_jsonl_with_torn(path: str | os.PathLike) -> tuple[list[dict], int]:
    """(records, bytes of a torn last line that were left out) of one JSONL file: :func:`read_jsonl`, for a caller
    that says when a file ends in a torn write."""
    return _parse(Path(path), Path(path).read_bytes())


def _parse(path: Path, data: bytes) -> tuple[list[dict], int]:
    """(records, torn bytes at the end)."""
    end = data.rfind(b"\n") + 1
    records = []
    for n, line in enumerate(data[:end].decode("utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            raise RecordsError(f"{path}:{n} is not a JSON record ({e}); fix or remove that line") from None
        if not isinstance(rec, dict):
            raise RecordsError(f"{path}:{n} is not a JSON object (a record is one object per line)")
        records.append(rec)
    return records, len(data) - end


def results_files(path: str | os.PathLike) -> list[Path]:
    """``path`` itself if a file, else the ``<protocol>.jsonl`` results files of a folder (not the sittings logs).
    RecordsError when there is none."""
    p = Path(path)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise RecordsError(f"{p} is neither a results folder nor a .jsonl file")
    files = sorted(f for f in p.glob("*.jsonl") if not f.name.endswith(RUNS_SUFFIX))
    if not files:
        raise RecordsError(f"{p} holds no <protocol>.jsonl results file (expected the --out of activegrasp bench run)")
    return files



def read_results(path: str | os.PathLike) -> list[dict]:
    """Every record of a results file or of a folder's results files (:func:`results_files`), in file order."""
    return [r for f in results_files(path) for r in read_jsonl(f)]


def latest_records(records: Iterable[dict]) -> dict[tuple[str, int], dict]:
    """(method, trial) -> its last record (a retried error is replaced by the retry), in first-seen order."""
    out: dict[tuple[str, int], dict] = {}
    for r in records:
        try:
            out[(r["method"], int(r["trial"]))] = r
        except (KeyError, TypeError, ValueError):
            text = json.dumps(r)
            raise RecordsError("not a benchmark record (a record of activegrasp bench run has 'method' and an integer "
                               f"'trial'): {text[:120] + ' ...' if len(text) > 120 else text}") from None
    return out


def read_sittings(results_path: str | os.PathLike) -> list[dict]:
    """The sittings logged beside a results file (``<protocol>.runs.jsonl``; [] when there is none)."""
    p = Path(results_path)
    runs = p.with_name(p.name.removesuffix(".jsonl") + RUNS_SUFFIX)
    return read_jsonl(runs) if runs.is_file() else []


# ------------------------------------------------------------------------------------------------------ writing
class ResultsLocked(RuntimeError):
    """Another run holds the results file's lock."""


class ResultsFile:
    """``<out>/<protocol>.jsonl``, locked for one run at a time: read back (a torn last line is cut off the file,
    :attr:`dropped_bytes` says how much), appended one flushed and fsynced line per trial."""

    def __init__(self, path: str | os.PathLike):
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
            raise ResultsLocked(f"{self.path} is being written by another run (its lock {self._lock.name} is held)") from None
        self.dropped_bytes = 0
        try:
            self.records = self._read_and_repair()
        except BaseException:
            self._lock.close()
            raise
        self._fh = open(self.path, "a", encoding="utf-8")

    def _read_and_repair(self) -> list[dict]:
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        records, torn = _parse(self.path, data)
        if torn:  # the run was killed while writing its last line
            self.dropped_bytes = torn
            with open(self.path, "r+b") as f:
                f.truncate(len(data) - torn)
        return records

    def append(self, rec: dict) -> None:
        self._fh.write(json.dumps(rec, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def read_all(self) -> list[dict]:
        """Every record now in the file (after this run's appends)."""
        return read_jsonl(self.path)

    def close(self) -> None:
        self._fh.close()
        self._lock.close()

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@functools.lru_cache(maxsize=1)
def sitting_code_revision() -> str | None:
    """The git commit of the code that runs this process's sittings (``+modified`` when tracked files differ from it;
    None for an installed package), looked up once: the version string alone does not say which code made a record."""
    from activegrasp_env.revision import code_revision

    return code_revision()


def sitting_entry(protocol: str, methods: list[str], ran: int, skipped: int, wall: float, workers, backend: str,
                  threads, reused: int = 0, interrupted: bool = False, host: dict | None = None) -> dict:
    """A sitting's line of ``<out>/<protocol>.runs.jsonl``: how long it took, on which machine."""
    entry = {"protocol": protocol, "methods": methods, "ran": ran, "skipped": skipped, "reused": reused,
             "wall_s": round(wall, 2),
             "trials_per_hour": round(ran / wall * 3600, 1) if wall > 0 and ran else None, "workers": workers,
             "backend": backend, "threads": threads, "host": platform.node(), "cpus": os.cpu_count(),
             "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "version": package_version(),
             "code_revision": sitting_code_revision(), "host_facts": host}
    if interrupted:
        entry["interrupted"] = True
    return entry


class SittingLog:
    """One line per sitting in ``<out>/<protocol>.runs.jsonl``, and a heartbeat for sittings that are killed.

    While a sitting runs, ``<protocol>.sitting.json`` holds the line it would log if it stopped now (rewritten
    atomically after each trial). A normal or interrupted (Ctrl-C) end logs the line and removes the heartbeat;
    a SIGKILL leaves it behind, and the next sitting on the same results file (which holds its lock, so no other
    run is writing) logs it as interrupted, up to its last finished trial."""

    def __init__(self, results_path: Path, protocol: str):
        self.runs = Path(results_path).with_name(f"{protocol}{RUNS_SUFFIX}")
        self.heartbeat = Path(results_path).with_name(f"{protocol}.sitting.json")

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
        atomic_write_text(self.heartbeat, json.dumps(entry))

    def log(self, entry: dict) -> None:
        self._append(entry)
        self.heartbeat.unlink(missing_ok=True)

    def _append(self, entry: dict) -> None:
        with open(self.runs, "a") as f:
            f.write(json.dumps(entry) + "\n")
