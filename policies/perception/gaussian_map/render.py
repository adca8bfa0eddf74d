"""Deprecated alias, kept for one version: the renderer now lives in ``backend`` (``render``, ``render_view``),
``render_torch`` (the pure-PyTorch reference: ``render_reference``, ``iter_pairs``, ``Pairs``), ``projection``
(``project``, ``Projection``, ``check_map``) and ``render_output`` (``RenderOutput``).

Nothing in the package imports this module.
"""
from __future__ import annotations

import warnings

from .backend import render, render_view
from .projection import Projection, check_map, project
from .render_output import RenderOutput
from .render_torch import Pairs, iter_pairs, render_reference

warnings.warn(
    "policies.perception.gaussian_map.render is deprecated and will be removed in the next version: import render / "
    "render_view from policies.perception.gaussian_map.backend (render_reference, iter_pairs: .render_torch; "
    "project, check_map: .projection; RenderOutput: .render_output)",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["Pairs", "Projection", "RenderOutput", "check_map", "iter_pairs", "project", "render", "render_reference",
           "render_view"]
