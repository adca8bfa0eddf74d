"""Deprecated alias, kept for one version: the compiled numba rasteriser is now ``raster_numba``.

Nothing in the package imports this module.
"""
from __future__ import annotations

import warnings

from .raster_numba import FISHER_FIELDS, Raster, fisher_numba, num_bands, render_numba, warm_up

warnings.warn(
    "policies.perception.gaussian_map.kernel is deprecated and will be removed in the next version: import from "
    "policies.perception.gaussian_map.raster_numba instead",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["FISHER_FIELDS", "Raster", "fisher_numba", "num_bands", "render_numba", "warm_up"]
