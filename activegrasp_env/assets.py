"""Fetching and verifying the YCB object files (stdlib only at import time: urllib, hashlib; tqdm lazily).

Command line::

    python -m activegrasp_env.assets download ycb [--dir D] [--base-url URL] [--only NAME ...]
    python -m activegrasp_env.assets verify ycb [--dir D]

Every file listed in the shipped manifest (``activegrasp_env/data/ycb_manifest.sha256``) is fetched
over HTTP(S), written to ``<file>.part`` (resumed with an HTTP ``Range`` request when a partial
``.part`` exists), checked against its sha256 and only then renamed into place. A file already present
with the right hash is skipped; a file whose hash comes out wrong is fetched once more from scratch,
and reported as failed if it is still wrong. Any failure gives a non-zero exit status. The progress bar
counts bytes; its total grows by each response's ``Content-Length`` as the file starts (the manifest
holds hashes only, no sizes).

Network down
------------
An HTTP error (404, 500, ...) is a per-file failure and is listed per file. An error that means the server
cannot be reached at all (DNS failure, connection refused or reset, network unreachable, timeout) on
:data:`NETWORK_GIVE_UP` files in a row, with no answer from the server in between, stops the download: the
remaining files are not tried, and the command line says so once, with the way out (``--base-url`` /
``ACTIVEGRASP_YCB_BASE_URL`` for a reachable mirror, or a local copy via ``ACTIVEGRASP_YCB_DIR``).

URL layout
----------
The manifest lists paths relative to the object directory (``./banana.urdf``, ``./banana/textured.obj``,
``./ycb_mass.json``, ``./LICENSE``). Two layouts map them to URLs:

* ``flat`` (default for any ``--base-url`` / ``ACTIVEGRASP_YCB_BASE_URL``): ``<base>/<path>``, i.e. the
  server mirrors the object directory itself (e.g. ``python -m http.server`` run inside a copy).
* ``upstream`` (default with the built-in :data:`DEFAULT_BASE_URL`): the layout of the upstream
  repository ``elpis-lab/YCB_Dataset`` at the pinned commit: ``LICENSE`` at the repository root,
  ``ycb_mass.json`` under ``scripts/`` (same content and sha256 as the manifest's ``./ycb_mass.json``),
  every object file under ``ycb/`` (see :func:`upstream_path`). The tests check this mapping against a
  loopback HTTP server that serves a tree laid out like the upstream repository (synthetic files, and
  the real YCB copy when ``ACTIVEGRASP_YCB_DIR`` is set); they do not reach the live server.
"""
from __future__ import annotations

import argparse
import errno
import hashlib
import os
import socket
import sys
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

UPSTREAM_REPO = "elpis-lab/YCB_Dataset"
UPSTREAM_COMMIT = "b7d8884aff05a801df77486fbc87ebdc7716b309"
DEFAULT_BASE_URL = f"https://raw.githubusercontent.com/{UPSTREAM_REPO}/{UPSTREAM_COMMIT}"
"""Raw-file root of the upstream repository at the commit the shipped manifest was made from."""

BASE_URL_ENV = "ACTIVEGRASP_YCB_BASE_URL"
YCB_DIR_ENV = "ACTIVEGRASP_YCB_DIR"
MANIFEST_PATH = Path(__file__).resolve().parent / "data" / "ycb_manifest.sha256"
_ROOT_LEVEL_FILES = ("LICENSE", "ycb_mass.json")
"""Manifest files that belong to no object (kept by every ``--only`` selection)."""
_UPSTREAM_PATHS = {"LICENSE": "LICENSE", "ycb_mass.json": "scripts/ycb_mass.json"}
"""Upstream repository paths of the manifest files that do not live under ``ycb/``."""
NETWORK_GIVE_UP = 3
"""Consecutive files failing on the network (no HTTP answer) after which a download stops."""
_NETWORK_ERRNOS = {errno.ENETUNREACH, errno.EHOSTUNREACH, errno.ENETDOWN, errno.EHOSTDOWN}
_CHUNK = 1 << 16


def read_manifest(path: str | os.PathLike | None = None) -> dict[str, str]:
    """Parse a ``sha256sum``-style manifest into {relative posix path: sha256 hex}."""
    path = Path(path) if path is not None else MANIFEST_PATH
    entries: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        digest, rel = line.split(maxsplit=1)
        rel = rel.lstrip("*")
        if rel.startswith("./"):
            rel = rel[2:]
        if rel.startswith("/") or ".." in Path(rel).parts:
            raise ValueError(f"unsafe path in manifest {path}: {rel!r}")
        entries[rel] = digest.lower()
    return entries


def manifest_object_names(manifest: dict[str, str] | None = None) -> list[str]:
    """Names of the objects in a manifest (those with a top-level ``<name>.urdf``), sorted."""
    manifest = read_manifest() if manifest is None else manifest
    return sorted(rel[:-5] for rel in manifest if "/" not in rel and rel.endswith(".urdf"))


def select_files(manifest: dict[str, str], only: list[str] | None) -> dict[str, str]:
    """The manifest entries of the named objects (plus the root-level files), or all if ``only`` is empty."""
    if not only:
        return dict(manifest)
    known = set(manifest_object_names(manifest))
    unknown = sorted(set(only) - known)
    if unknown:
        raise ValueError(f"unknown YCB object(s) {unknown}; valid: {sorted(known)}")
    keep = {}
    for rel, digest in manifest.items():
        head = rel.split("/", 1)[0]
        if rel in _ROOT_LEVEL_FILES or head in only or (head.endswith(".urdf") and head[:-5] in only):
            keep[rel] = digest
    return keep


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's content."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def upstream_path(rel: str) -> str:
    """Path in the upstream repository of manifest path ``rel``.

    ``LICENSE`` is at the repository root, ``ycb_mass.json`` is ``scripts/ycb_mass.json`` and every object
    file (``<name>.urdf``, ``<name>/...``) is under ``ycb/``.
    """
    return _UPSTREAM_PATHS.get(rel, f"ycb/{rel}")


def file_url(base_url: str, rel: str, layout: str = "flat") -> str:
    """URL of manifest path ``rel`` under ``base_url`` for the given layout ("flat" or "upstream")."""
    if layout == "flat":
        path = rel
    elif layout == "upstream":
        path = upstream_path(rel)
    else:
        raise ValueError(f"unknown layout {layout!r}; valid: 'flat', 'upstream'")
    return f"{base_url.rstrip('/')}/{urllib.parse.quote(path)}"


def verify_dir(directory: str | os.PathLike, manifest: dict[str, str] | None = None) -> tuple[list[str], list[str]]:
    """Check a directory against a manifest; returns (missing paths, paths with a wrong hash)."""
    manifest = read_manifest() if manifest is None else manifest
    directory = Path(directory)
    missing, bad = [], []
    for rel, digest in sorted(manifest.items()):
        p = directory / rel
        if not p.is_file():
            missing.append(rel)
        elif sha256_file(p) != digest:
            bad.append(rel)
    return missing, bad


@dataclass
class DownloadReport:
    """Outcome of :func:`download`: which manifest files were fetched, skipped, or failed (with why).

    ``network_error`` is set (to the first of the network errors) when the download stopped because the
    server could not be reached; the files it did not get to, or that failed on the network just before it
    stopped, are then in ``unfetched`` rather than ``failed``.
    """

    fetched: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    refetched: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    unfetched: list[str] = field(default_factory=list)
    network_error: str | None = None

    @property
    def ok(self) -> bool:
        """True when every requested file is present with the right hash."""
        return not self.failed and self.network_error is None


def is_network_error(exc: BaseException) -> bool:
    """True when ``exc`` means the server was not reached or did not answer (no HTTP status at all).

    DNS failures, refused / reset / aborted connections, unreachable networks and timeouts count; an
    :class:`urllib.error.HTTPError` (the server answered, e.g. 404) does not, nor does a malformed URL.
    """
    if isinstance(exc, urllib.error.HTTPError):
        return False
    if isinstance(exc, urllib.error.URLError):
        exc = exc.reason
        if not isinstance(exc, BaseException):  # e.g. "unknown url type"
            return False
    if isinstance(exc, (socket.gaierror, ConnectionError, TimeoutError, socket.timeout)):
        return True
    return isinstance(exc, OSError) and exc.errno in _NETWORK_ERRNOS


def _grow_total(progress, nbytes: int) -> None:
    """Add a starting response's ``nbytes`` to a tqdm bar's byte total."""
    if progress is not None:
        progress.total = (progress.total or 0) + nbytes
        progress.refresh()


def _fetch_to_part(url: str, part: Path, timeout: float, progress=None) -> None:
    """Download ``url`` into ``part``, resuming from its current size with an HTTP Range request.

    ``progress`` (a tqdm bar, optional) gets the response's ``Content-Length`` added to its total and is
    advanced by every byte written.
    """
    offset = part.stat().st_size if part.exists() else 0
    req = urllib.request.Request(url, headers={"User-Agent": "activegrasp-assets/1"})
    if offset:
        req.add_header("Range", f"bytes={offset}-")
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)
    except urllib.error.HTTPError as e:
        if e.code == 416 and offset:  # nothing left to fetch (or a stale .part): let the hash decide
            e.close()  # an HTTPError holds the response body open
            return
        raise
    with resp:
        status = getattr(resp, "status", 200)
        mode = "ab"
        if offset and status != 206:  # server ignored Range: start over
            mode = "wb"
        length = resp.headers.get("Content-Length", "")
        if length.isdigit():
            _grow_total(progress, int(length))
        with open(part, mode) as f:
            for chunk in iter(lambda: resp.read(_CHUNK), b""):
                f.write(chunk)
                if progress is not None:
                    progress.update(len(chunk))


def _fetch_verified(url: str, dest: Path, digest: str, timeout: float, progress=None) -> tuple[str, str | None]:
    """Fetch ``url`` to ``dest`` through ``<dest>.part`` and check its sha256, retrying once from scratch.

    Returns ``(outcome, error)``: outcome is "fetched", "refetched" (right on the second try),
    "failed" (error says why) or "network" (the server was not reached; error says how).
    A ``.part`` is kept after a transfer error, for a later resume, and removed after a hash mismatch.
    """
    part = dest.with_name(dest.name + ".part")
    error = None
    for attempt in range(2):  # second attempt: from scratch after a hash mismatch
        try:
            _fetch_to_part(url, part, timeout, progress)
        except (urllib.error.URLError, OSError, ValueError) as e:
            return ("network" if is_network_error(e) else "failed"), f"{type(e).__name__}: {e} ({url})"
        got = sha256_file(part) if part.exists() else None
        if got == digest:
            os.replace(part, dest)
            return ("refetched" if attempt else "fetched"), None
        error = f"sha256 mismatch: expected {digest}, got {got} ({url})"
        part.unlink(missing_ok=True)
    return "failed", error


def _resolve_source(base_url: str | None, layout: str | None) -> tuple[str, str]:
    """The base URL (argument, else ``$ACTIVEGRASP_YCB_BASE_URL``, else the default) and its layout."""
    if base_url is None:
        base_url = os.environ.get(BASE_URL_ENV) or DEFAULT_BASE_URL
    if layout is None:
        layout = "upstream" if base_url.rstrip("/") == DEFAULT_BASE_URL.rstrip("/") else "flat"
    return base_url, layout


def download(
    directory: str | os.PathLike,
    base_url: str | None = None,
    only: list[str] | None = None,
    layout: str | None = None,
    manifest: dict[str, str] | None = None,
    timeout: float = 60.0,
    progress: bool = True,
) -> DownloadReport:
    """Fetch the manifest's files (or those of ``only`` objects) into ``directory`` and verify them.

    Stops early, setting ``report.network_error``, after :data:`NETWORK_GIVE_UP` files in a row fail
    without an answer from the server (see the module docstring).
    """
    from tqdm import tqdm  # lazily: importing this module needs the standard library only

    base_url, layout = _resolve_source(base_url, layout)
    manifest = read_manifest() if manifest is None else manifest
    files = sorted(select_files(manifest, only).items())
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    report = DownloadReport()
    streak: list[tuple[str, str]] = []  # (path, error) of the files failing on the network in a row
    bar = tqdm(total=0, unit="B", unit_scale=True, desc="YCB", disable=not progress)
    try:
        for i, (rel, digest) in enumerate(files):
            bar.set_postfix_str(f"{i + 1}/{len(files)} {rel[-40:]}")
            dest = directory / rel
            if dest.is_file() and sha256_file(dest) == digest:
                report.skipped.append(rel)
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            outcome, error = _fetch_verified(file_url(base_url, rel, layout), dest, digest, timeout, bar)
            if outcome == "network":
                streak.append((rel, error))
                if len(streak) >= NETWORK_GIVE_UP:
                    report.network_error = streak[0][1]
                    report.unfetched = [r for r, _ in streak] + [r for r, _ in files[i + 1:]]
                    break
                continue
            report.failed.update(streak)  # the server answered: earlier network failures were per-file
            streak.clear()
            if outcome == "failed":
                report.failed[rel] = error
            else:
                (report.refetched if outcome == "refetched" else report.fetched).append(rel)
        if report.network_error is None:  # a streak too short to stop at, at the end of the list
            report.failed.update(streak)
    finally:
        bar.close()
    return report


def _network_help(base_url: str) -> str:
    """The one message for an unreachable server, with the ways around it."""
    return (
        f"cannot reach the YCB server at {base_url} (no network, DNS failure, refused connection or timeout).\n"
        f"  Use a reachable mirror: --base-url URL (or export {BASE_URL_ENV}=URL; add --layout upstream if it\n"
        f"  mirrors the upstream repository), or a local copy of the files: export {YCB_DIR_ENV}=/path/to/ycb"
    )


def _missing_help(directory: str) -> str:
    return (
        f"get them with:\n  python -m activegrasp_env.assets download ycb --dir {directory}\n"
        f"then:\n  export {YCB_DIR_ENV}={directory}"
    )


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the process exit status."""
    parser = argparse.ArgumentParser(prog="python -m activegrasp_env.assets", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    default_dir = os.environ.get(YCB_DIR_ENV) or str(Path("~/.cache/activegrasp/ycb").expanduser())
    for cmd in ("download", "verify"):
        sp = sub.add_parser(cmd, help=f"{cmd} an object set's files")
        sp.add_argument("dataset", choices=["ycb"])
        sp.add_argument("--dir", default=default_dir, help=f"target directory (default: ${YCB_DIR_ENV} or {default_dir})")
        sp.add_argument("--only", action="append", metavar="NAME", help="only this object (repeatable)")
        if cmd == "download":
            sp.add_argument("--base-url", default=None,
                            help=f"server root (default: ${BASE_URL_ENV} or {DEFAULT_BASE_URL})")
            sp.add_argument("--layout", choices=["flat", "upstream"], default=None,
                            help="URL layout (default: upstream for the built-in URL, flat otherwise)")
            sp.add_argument("--timeout", type=float, default=60.0, help="per-request timeout, seconds")
            sp.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    manifest = read_manifest()
    try:
        files = select_files(manifest, args.only)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    directory = str(Path(args.dir).expanduser().resolve())
    if args.command == "verify":
        missing, bad = verify_dir(directory, files)
        for rel in missing:
            print(f"MISSING  {rel}", file=sys.stderr)
        for rel in bad:
            print(f"BAD HASH {rel}", file=sys.stderr)
        if missing or bad:
            print(f"{len(missing)} missing and {len(bad)} corrupt of {len(files)} files in {directory}; "
                  + _missing_help(directory), file=sys.stderr)
            return 1
        print(f"OK: {len(files)} files verified in {directory}")
        return 0
    base_url, layout = _resolve_source(args.base_url, args.layout)
    report = download(directory, base_url=base_url, only=args.only, layout=layout,
                      timeout=args.timeout, progress=not args.quiet)
    print(f"{len(report.fetched)} fetched, {len(report.refetched)} re-fetched after a bad hash, "
          f"{len(report.skipped)} already present, {len(report.failed)} failed"
          + (f", {len(report.unfetched)} not fetched (server unreachable)" if report.network_error else "")
          + f" -> {directory}")
    for rel, why in sorted(report.failed.items()):
        print(f"FAILED {rel}: {why}", file=sys.stderr)
    if report.network_error is not None:
        print(f"error: {_network_help(base_url)}\n  (stopped after {NETWORK_GIVE_UP} files in a row failed "
              f"on the network; first: {report.network_error})", file=sys.stderr)
    if not report.ok:
        return 1
    print(f"done; now: export {YCB_DIR_ENV}={directory}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
