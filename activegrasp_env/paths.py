"""Where the project finds pybullet's data and keeps its cache of derived files."""
from __future__ import annotations

import os
from pathlib import Path

import pybullet_data


CACHE_DIR_ENV = "ACTIVEGRASP_CACHE_DIR"
"""Environment variable naming the cache directory of derived files (collision hulls, URDFs)."""


def pybullet_data_dir() -> Path:
    """The directory of the data files that ship with pybullet."""
    return Path(pybullet_data.getDataPath())


def panda_urdf() -> Path:
    """Path of the Franka Panda URDF shipped with pybullet."""
    return pybullet_data_dir() / "franka_panda" / "panda.urdf"


def cache_dir() -> Path:
    """The cache for derived files: ``$ACTIVEGRASP_CACHE_DIR`` or ``~/.cache/activegrasp``."""
    d = Path(os.environ.get(CACHE_DIR_ENV) or "~/.cache/activegrasp").expanduser()
    d.mkdir(parents=True, exist_ok=True)
    return d
