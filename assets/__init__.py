"""The files the product ships (installed as the package ``activegrasp_assets``; in the repository, ``assets/``).

* ``models/``: the trained grasp-model checkpoints and their model card.
* ``scenes/<set>/``: the fixed benchmark scenes; ``scenes/pool/<set>/``: the scene pools that seeded env resets
  draw from.

Every module finds these files through :func:`asset_path`, the one place that knows where they live: an
installed wheel, an editable install or a checkout all resolve through :mod:`importlib.resources`.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["ASSETS_DIR", "asset_path"]

ASSETS_DIR = Path(str(resources.files(__name__)))
"""The folder of the shipped files (``site-packages/activegrasp_assets`` in a wheel, ``assets/`` in a checkout)."""


def asset_path(*parts: str) -> Path:
    """Path of a shipped file or folder, e.g. ``asset_path("models", "ebm.pt")`` (it may not exist)."""
    return ASSETS_DIR.joinpath(*parts)
