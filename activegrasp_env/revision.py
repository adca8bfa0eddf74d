"""Which code made a file: the git commit of this checkout, for the manifests of long jobs.

Datasets are regenerable byte for byte by the same code, but a later commit may label a few grasps
differently, so a dataset records the revisions that wrote it.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def code_revision(root: str | Path = ROOT) -> str | None:
    """The commit of the git checkout at ``root`` (40 hex digits, ``+modified`` when tracked files differ from
    it), or None outside a git checkout (an installed package) or without git."""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    rev = head.stdout.strip()
    return rev + ("+modified" if dirty.returncode == 0 and dirty.stdout.strip() else "")
