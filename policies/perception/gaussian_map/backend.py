"""The renderer's entry point: ``render`` / ``render_view`` run the backend that ``RenderConfig.backend`` names.

"numba" (default): the compiled kernels of ``raster_numba.py``; "torch": the pure-PyTorch reference of
``render_torch.py``. Both are differentiable and compute the same definition.
"""
from __future__ import annotations

import numpy as np

from activegrasp_env.types import CameraIntrinsics

from .cameras import Cameras
from .config import RenderConfig
from .gaussians import GaussianMap
from .render_output import RenderOutput
from .render_torch import render_reference


def render(gmap: GaussianMap, cams: Cameras, cfg: RenderConfig = RenderConfig()) -> RenderOutput:
    """Render colour, expected depth, target probability and alpha of ``gmap`` in every camera of ``cams``.

    ``cfg.backend`` picks the implementation: "numba" (default; the compiled kernels of ``raster_numba.py``) or
    "torch" (the pure-PyTorch reference of ``render_torch.py``). Both are differentiable and compute the same
    definition.
    """
    if cfg.backend == "numba":
        from .raster_numba import render_numba  # imported on first use: the torch backend never loads numba

        return render_numba(gmap, cams, cfg)
    return render_reference(gmap, cams, cfg)


def render_view(
    gmap: GaussianMap, pose: np.ndarray, intrinsics: CameraIntrinsics, cfg: RenderConfig = RenderConfig()
) -> RenderOutput:
    """Render one camera (world-from-camera ``pose``, OpenCV convention); outputs keep a leading V=1 axis."""
    return render(gmap, Cameras.from_poses(pose, intrinsics, gmap.dtype), cfg)
