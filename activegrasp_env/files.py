"""Writing files so that a reader never sees half of one: the one home of the project's atomic writes.

Every writer puts the bytes in a temporary file beside the target (same folder, so the rename stays on one file
system) and ``os.replace``\\ s it into place; a write that fails leaves the old file and no temporary behind. A
process killed mid-write (SIGKILL) may leave a ``.<name>.*.tmp`` file, never a torn target. Simulator-free:
policies may use it.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "exclusive"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; on a normal exit it replaces ``path``, on an exception it
    is removed. ``suffix`` ends the temporary name (e.g. ``".zip"`` for writers that insist on one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)


@contextlib.contextmanager
def exclusive(path: str | os.PathLike) -> Iterator[None]:
    """Hold an advisory lock on ``path`` (created if missing, never removed) for the block: one holder at a time
    across processes, so that concurrent builders of one cache entry do the work once (the others wait, then find
    it built). Where ``fcntl`` is missing (Windows) it holds nothing; the atomic writes still keep files whole."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
