"""The benchmark runner: every (method, trial) of a protocol, resumable, over worker processes or a Ray cluster.

    activegrasp bench run --protocol quick --methods random+antipodal --out results/
    activegrasp bench run --protocol paper400 --methods random+ebm fisherrf+ebm --out results/ --workers 2
    activegrasp bench run --protocol paper400 --methods activegrasp --out results/ --backend ray --address auto

Each finished trial is one JSON line appended to ``<out>/<protocol>.jsonl`` and flushed (and fsynced): a
killed run, started again with the same arguments, reads the (method, trial) keys already there back, drops
a partly written last line, and runs only the rest, so no trial is lost or run twice. A trial that raises is
recorded with outcome ``"error"`` and its traceback, and the run goes on. Workers are processes started with
the ``spawn`` context (``--workers N``, default 1; ``--workers 0`` runs trials in this process); each builds
its envs and policies once and reuses them. ``--backend ray`` spreads the same work over Ray actors (the
optional extra: ``pip install "activegrasp[ray]"``). The record's fields and the whole workflow are in
``docs/benchmark.md``.

This module decides what runs (the units not yet recorded, reuse from other protocols, the sittings log); a trial
itself is :class:`benchmarks.trial_worker.TrialWorker`, where it runs is :mod:`benchmarks.backends`, and the
results file is :mod:`benchmarks.records`.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from .backends import BACKENDS, WorkerSetup, import_ray, run_inline, run_processes, run_ray
from .host import describe, host_facts_for, record_bits_key
from .kept_views import KEPT_KEY, save_kept
from .methods import DEFAULT_GRASP_POLICY, parse_methods
from .protocol import Protocol, ProtocolError, load_protocol, protocol_hash, trial_hashes, trial_list
from .records import (RecordsError, ResultsFile, ResultsLocked, RunContext, SittingLog, latest_records,
                      package_version, read_jsonl, results_files, sitting_entry)


class RunError(RuntimeError):
    """A run that cannot start (results file of another protocol or version, locked file, bad arguments)."""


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


def reusable_records(sources: Iterable[str | os.PathLike], version: str) -> dict[tuple[str, str], dict]:
    """(method, trial fingerprint) -> record, from other results files (or folders of them) of this package
    version; errors are left out. Records written before fingerprints were stored get theirs from the shipped
    protocol of their name, provided its hash still matches theirs (the protocol file is unchanged)."""
    files: list[Path] = []
    for src in sources:
        if not Path(src).exists():
            raise RunError(f"--reuse {src}: no such results file or folder")
        try:
            files += results_files(src)
        except RecordsError as e:
            raise RunError(f"--reuse {src}: {e}") from None
    found: dict[tuple[str, str], dict] = {}
    hashes: dict[tuple[str, str], list[str] | None] = {}
    for f in files:
        try:
            latest = latest_records(read_jsonl(f))
        except RecordsError as e:
            raise RunError(f"--reuse: {f} is not a results file, so name the <protocol>.jsonl files to copy from "
                           f"({e})") from None
        for r in latest.values():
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
        reuse: Iterable[str | os.PathLike] | None = None, reuse_across_hosts: bool = False,
        keep_views: bool = False) -> RunSummary:
    """Run every (method, trial) of ``protocol`` not yet in ``<out>/<protocol>.jsonl``; returns a summary.

    ``workers``: processes (or Ray actors); 0 runs in this process (process backend only). ``threads``: torch
    threads per worker (1 by default: the same arithmetic whatever the number of workers). ``retry_errors``
    runs again the trials recorded as errors (the new record supersedes the old). ``limit`` caps the trials run
    in this sitting. ``reuse``: other results files or folders; a missing (method, trial) whose trial another
    protocol shares (same env settings, scene file, target and seed: :func:`~benchmarks.protocol.trial_hashes`),
    or the same protocol's trial in another folder (a study's rows promoted into the leaderboard's folder),
    and which was recorded there by this package version is copied from there instead of run, marked
    ``reused_from`` (runs are deterministic on one host, so running it again there would give the same record up
    to wall times). Only records of a bit-compatible host (same :func:`benchmarks.host.bits_key`) are copied;
    ``reuse_across_hosts`` copies the others too (their ``host_facts`` say where they came from). Resuming a
    results file written on another host is allowed (every record keeps its own host facts) and warned about.
    ``keep_views``: the workers draw every trial they run, saved in ``<out>/<protocol>.views/`` for the results
    website (:mod:`benchmarks.kept_views`; the records are the same either way).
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
    try:
        results = ResultsFile(path)
    except (ResultsLocked, RecordsError) as e:
        raise RunError(str(e)) from None
    with results:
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
                if src is None:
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
        scenes = {f: json.loads(Path(f).read_text()) for f in dict.fromkeys(t.scene_file for _, t in units)}
        setup = WorkerSetup(proto, digest, len(trials), threads, scenes,
                            RunContext(proto.name, digest, len(trials), version, proto.renderer, here),
                            keep_views=bool(keep_views))
        n_workers = workers if workers is not None else 1
        if backend == "ray":
            stream = run_ray(units, setup, workers, address)
        elif n_workers == 0:
            stream = run_inline(units, setup)
        else:
            stream = run_processes(units, setup, n_workers)
        tally = _Tally([m.name for m in specs], latest.values())
        bar = _progress_bar(len(trials) * len(specs), skipped + reused, proto.name, progress)
        bar.set_postfix_str(tally.text(), refresh=False)
        n_used = n_workers if backend == "process" else (workers or 0)
        ran, finished = 0, False
        method_names = [m.name for m in specs]
        sitting = SittingLog(path, proto.name)
        sitting.recover()  # a sitting killed before it could log itself (SIGKILL, end of a login session)

        def entry(interrupted: bool) -> dict:
            return sitting_entry(proto.name, method_names, ran, skipped, time.perf_counter() - t0, n_used, backend,
                              threads, reused, interrupted, here)

        try:
            sitting.beat(entry(True))
            for rec in stream:
                kept = rec.pop(KEPT_KEY, None)
                rec["trial_hash"] = fingerprints[int(rec["trial"])]
                if kept is not None:  # before the record: a record on file has its views (unless they failed)
                    if save_kept(path, rec, kept) is None:
                        print(f"--keep-views: trial {rec['trial']} of {rec['method']} was not drawn: {kept.get('error')}",
                              file=sys.stderr)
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
            # killed outright is logged by the next one from its heartbeat (``SittingLog``).
            sitting.log(sitting_entry(proto.name, method_names, ran, skipped, wall, n_used, backend, threads, reused,
                                   interrupted=not finished, host=here))
    return RunSummary(path, read_jsonl(path), ran, skipped, wall, n_used, backend, reused)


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


class _Tally:
    """Running success counts per method, for the progress bar."""

    def __init__(self, methods: list[str], records: Iterable[dict]):
        self.counts = {m: [0, 0] for m in methods}
        for r in records:
            self.add(r)

    def add(self, r: dict) -> None:
        c = self.counts.get(r["method"])
        if c is None or r.get("outcome") == "error":
            return
        if r.get("table"):  # a view-table trial: its grasps
            from .view_table import table_outcome_counts

            k, n = table_outcome_counts(r["table"])
            c[0] += k
            c[1] += n
            return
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


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a batch scheduler's stop), turned into the same orderly stop as Ctrl-C: the finished
    trials are kept and the sitting is logged as interrupted."""


def _raise_terminated(signum, frame):
    raise Terminated


class OrderlyStop:
    """The stop of a long command (``bench run``, ``bench table``) on Ctrl-C or SIGTERM: a context manager that
    turns SIGTERM into :class:`Terminated` while it is open, and on either signal prints one line saying that the
    finished trials are kept in ``out`` and that the same command resumes, instead of a traceback. After the
    block, ``rc`` is None (no stop) or the exit status (130 for Ctrl-C, 143 for SIGTERM)::

        with OrderlyStop("activegrasp bench run", out) as stop:
            summary = run(...)
        if stop.rc is not None:
            return stop.rc

    The trials finished before the signal are in the results file and the sitting is logged (:func:`run`'s
    ``finally``); the ones in flight run again next time."""

    def __init__(self, prog: str, out: str | Path):
        self.prog, self.out, self.rc = prog, str(out), None
        self._previous = None

    def __enter__(self) -> "OrderlyStop":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, _raise_terminated)
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
            self._previous = None
        if not isinstance(exc, KeyboardInterrupt):
            return False
        term = isinstance(exc, Terminated)
        print(f"\n{self.prog}: {'terminated (SIGTERM)' if term else 'interrupted'}; the finished trials are kept in "
              f"{self.out}, and the same command resumes", file=sys.stderr)
        self.rc = 143 if term else 130
        return True


def main(argv: list[str] | None = None) -> int:
    """``activegrasp bench run``: run a protocol, then print its table."""
    ap = argparse.ArgumentParser(prog="activegrasp bench run", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", required=True, help="a shipped protocol (quick, paper100, paper400) or a .toml path")
    ap.add_argument("--methods", nargs="+", required=True,
                    help="selector+grasp, e.g. random+antipodal fisherrf+ebm random10+ebm my_pkg.mod:Sel+ebm; a selector "
                         f"alone (activegrasp) takes the default grasp policy, {DEFAULT_GRASP_POLICY}")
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
                    help="other results files or folders: trials they share with this one (same env settings, "
                         "scene, target and seed), recorded by this package version, are copied instead of run, e.g. "
                         "--reuse results/paper100 for paper400's first repetition, or a study's folder of the same "
                         "protocol to bring its rows into this one; only records made on a bit-compatible host are "
                         "copied")
    ap.add_argument("--reuse-across-hosts", action="store_true",
                    help="with --reuse: copy records made on other hosts too (they keep their host facts)")
    ap.add_argument("--keep-views", action="store_true",
                    help="draw every trial's views (colour and depth, target outlined, the executed grasp, the "
                         "candidate cap with the selector's scores) into OUT/<protocol>.views/ for `bench report "
                         "--html`, which then shows every trial without re-running it (about 30 kB per trial and "
                         "method; the records are the same)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--no-table", action="store_true", help="do not print the table at the end")
    a = ap.parse_args(argv)
    if a.address and a.backend != "ray":
        ap.error("--address is for --backend ray")
    workers = a.workers if a.workers is not None else (None if a.backend == "ray" and a.address else 1)
    try:
        with OrderlyStop("activegrasp bench run", a.out) as stop:
            summary = run(a.protocol, a.methods, a.out, workers=workers, backend=a.backend, address=a.address,
                          threads=a.threads, progress=not a.no_progress, retry_errors=a.retry_errors, limit=a.limit,
                          reuse=a.reuse, reuse_across_hosts=a.reuse_across_hosts, keep_views=a.keep_views)
    except (RunError, ValueError, FileNotFoundError, ImportError) as e:
        print(f"activegrasp bench run: {e}", file=sys.stderr)
        return 2
    if stop.rc is not None:
        return stop.rc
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
