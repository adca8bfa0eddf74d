"""The Gaussian map's parameters and their initialisation from RGB-D views."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from activegrasp_env.types import RGBDView, unproject

from .cameras import check_view

SH_C0 = 0.28209479177387814
"""Degree-0 real spherical-harmonic constant: colour = SH_C0 * sh0 + 0.5."""

PARAM_NAMES = ("means", "log_scales", "opacity_logits", "sh0", "semantic_logits")
"""Names of the optimised parameter tensors, in a fixed order."""


@dataclass
class GaussianMap:
    """Isotropic 3D Gaussians with colour (SH degree 0), opacity and a target-vs-background logit."""

    means: torch.Tensor
    """(N, 3) world positions (metres)."""
    log_scales: torch.Tensor
    """(N,) log of the isotropic standard deviation (metres)."""
    opacity_logits: torch.Tensor
    """(N,) logit of the opacity."""
    sh0: torch.Tensor
    """(N, 3) degree-0 SH coefficients; RGB in [0, 1] is SH_C0 * sh0 + 0.5 (not clamped in the renderer)."""
    semantic_logits: torch.Tensor
    """(N,) logit of the probability that the Gaussian belongs to the target object."""

    def __post_init__(self) -> None:
        n = self.means.shape[0]
        shapes = {
            "means": (n, 3), "log_scales": (n,), "opacity_logits": (n,), "sh0": (n, 3), "semantic_logits": (n,),
        }
        for name, shape in shapes.items():
            t = getattr(self, name)
            if not torch.is_tensor(t) or tuple(t.shape) != shape:
                raise ValueError(f"{name} must be a tensor of shape {shape}, got {getattr(t, 'shape', type(t))}")

    def __len__(self) -> int:
        return int(self.means.shape[0])

    @property
    def dtype(self) -> torch.dtype:
        """Floating dtype of the parameters."""
        return self.means.dtype

    @property
    def scales(self) -> torch.Tensor:
        """(N,) isotropic standard deviations (metres)."""
        return self.log_scales.exp()

    @property
    def opacities(self) -> torch.Tensor:
        """(N,) opacities in (0, 1)."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def colors(self) -> torch.Tensor:
        """(N, 3) RGB colours (nominally in [0, 1])."""
        return SH_C0 * self.sh0 + 0.5

    @property
    def semantic_probs(self) -> torch.Tensor:
        """(N,) probability of belonging to the target."""
        return torch.sigmoid(self.semantic_logits)

    def params(self) -> dict[str, torch.Tensor]:
        """The parameter tensors by name (see PARAM_NAMES)."""
        return {k: getattr(self, k) for k in PARAM_NAMES}

    def requires_grad_(self, flag: bool = True) -> "GaussianMap":
        """Set requires_grad on every parameter tensor (in place); returns self."""
        for t in self.params().values():
            t.requires_grad_(flag)
        return self

    def detach(self) -> "GaussianMap":
        """A copy whose tensors are detached clones."""
        return GaussianMap(**{k: v.detach().clone() for k, v in self.params().items()})

    def to(self, dtype: torch.dtype) -> "GaussianMap":
        """A detached copy in ``dtype``."""
        return GaussianMap(**{k: v.detach().to(dtype).clone() for k, v in self.params().items()})

    def select(self, index: torch.Tensor) -> "GaussianMap":
        """A detached map holding only the Gaussians at ``index`` (bool mask or integer indices)."""
        return GaussianMap(**{k: v.detach()[index].clone() for k, v in self.params().items()})

    @staticmethod
    def concat(a: "GaussianMap", b: "GaussianMap") -> "GaussianMap":
        """A detached map holding the Gaussians of ``a`` followed by those of ``b``."""
        return GaussianMap(**{k: torch.cat([getattr(a, k).detach(), getattr(b, k).detach()]) for k in PARAM_NAMES})

    @staticmethod
    def empty(dtype: torch.dtype = torch.float32) -> "GaussianMap":
        """A map with no Gaussians."""
        z = lambda *s: torch.zeros(*s, dtype=dtype)  # noqa: E731
        return GaussianMap(z(0, 3), z(0), z(0), z(0, 3), z(0))


def gaussians_from_view(
    view: RGBDView,
    select: np.ndarray | None = None,
    stride: int = 2,
    target_stride: int = 1,
    opacity: float = 0.8,
    scale_factor: float = 0.6,
    semantic_logit: float = 3.0,
    dtype: torch.dtype = torch.float32,
) -> GaussianMap:
    """New Gaussians unprojected from the view's finite-depth pixels (optionally only where ``select``)."""
    check_view(view)
    if not np.isfinite(semantic_logit) or semantic_logit <= 0:
        raise ValueError(f"semantic_logit must be finite and positive, got {semantic_logit}")
    if not 0.0 < opacity < 1.0:
        raise ValueError(f"opacity must be in (0, 1), got {opacity}")
    k = view.intrinsics
    depth = np.asarray(view.depth, dtype=np.float64)
    mask = np.asarray(view.target_mask, dtype=bool)
    h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    grid_bg = (vv % stride == 0) & (uu % stride == 0)
    grid_fg = (vv % target_stride == 0) & (uu % target_stride == 0)
    keep = np.isfinite(depth) & np.where(mask, grid_fg, grid_bg)
    if select is not None:
        keep &= np.asarray(select, dtype=bool)
    v, u = np.nonzero(keep)
    d = depth[v, u]
    pw = unproject(depth, k, view.pose, keep)
    st = np.where(mask[v, u], target_stride, stride)
    scale = scale_factor * st * d / (0.5 * (k.fx + k.fy))
    rgb = np.asarray(view.rgb, dtype=np.float64)[v, u] / 255.0
    # Semantic initialisation from the target mask with FINITE logits (+-semantic_logit). The reference
    # implementation used logit(mask) = logit(0 or 1) = -inf / +inf, which makes the semantic probability
    # stick at exactly 0 or 1 with zero (or NaN) gradient, so the channel could never be corrected.
    sem = np.where(mask[v, u], semantic_logit, -semantic_logit)
    t = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=dtype)  # noqa: E731
    n = len(d)
    return GaussianMap(
        means=t(pw),
        log_scales=t(np.log(scale)),
        opacity_logits=t(np.full(n, np.log(opacity / (1 - opacity)))),
        sh0=t((rgb - 0.5) / SH_C0),
        semantic_logits=t(sem),
    )
