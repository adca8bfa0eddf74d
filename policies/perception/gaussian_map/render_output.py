"""The images a render returns (either backend)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class RenderOutput:
    """Rendered images of a batch of V views."""

    rgb: torch.Tensor
    """(V, H, W, 3) composited colour (no background colour)."""
    depth: torch.Tensor
    """(V, H, W) expected depth sum_k w_k z_k (metres; not normalised by alpha)."""
    semantic: torch.Tensor
    """(V, H, W) composited target probability sum_k w_k p_k."""
    alpha: torch.Tensor
    """(V, H, W) accumulated alpha sum_k w_k."""
    median_depth: torch.Tensor
    """(V, H, W) z of the Gaussian at which transmittance crosses 0.5 (inf if it never does); not differentiable."""

    def normalized_depth(self, min_alpha: float = 0.5) -> torch.Tensor:
        """(V, H, W) depth / alpha where alpha >= min_alpha, inf elsewhere."""
        d = self.depth / self.alpha.clamp_min(1e-12)
        return torch.where(self.alpha >= min_alpha, d, torch.full_like(d, math.inf))
