"""The grasp energy network: a Vector Neurons scene encoder, gripper anchors, success / failure logits, SDF head.

Equivariance by construction: points are centred on the target's centroid (translation), the scene encoder
is built from Vector Neurons layers (rotation-equivariant vector features), and everything the heads see
is expressed in a frame the encoder predicts from the scene (``Z``, three equivariant vectors), so the
logits are invariant when the scene and the grasp are rotated together.

Shapes: ``points`` (B, N, 4) rows ``[x y z l]``; grasps ``T`` (B, G, 4, 4) world-from-grasp and widths
(B, G); the noise level ``sigma`` (B, G) or a scalar.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .pooling import pool

EPS = 1e-6


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the energy network."""

    channels: int = 32
    """Vector-neuron channels of the scene encoder (each a 3-vector)."""
    knn: int = 16
    """Neighbours of each point in the encoder's edge layer."""
    hidden: int = 128
    """Width of the invariant MLPs (anchor PointNet, heads)."""
    noise_features: int = 16
    """Sinusoidal features of log sigma."""
    pool_knn: int = 16
    """Scene points pooled at each anchor or SDF query."""
    pool_radius: float = 0.01
    """Length scale (m) of the Gaussian weights that pool point features at an anchor or SDF query."""


# -- Vector Neurons -------------------------------------------------------------------------------------------
class VNLinear(nn.Module):
    """(..., C_in, 3) -> (..., C_out, 3): a linear map over channels, applied to each vector alike."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(c_out, c_in) / math.sqrt(c_in))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("oc,...cd->...od", self.weight, x)


class VNLeakyReLU(nn.Module):
    """The Vector Neurons nonlinearity: each vector loses (a share of) its component against a learned direction."""

    def __init__(self, channels: int, slope: float = 0.2):
        super().__init__()
        self.direction = VNLinear(channels, channels)
        self.slope = slope

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d = self.direction(x)
        dot = (x * d).sum(-1, keepdim=True)
        dn = (d * d).sum(-1, keepdim=True) + EPS
        cut = torch.where(dot >= 0, torch.zeros_like(dot), dot / dn)
        return x - (1 - self.slope) * cut * d


class VNBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.lin, self.act = VNLinear(c_in, c_out), VNLeakyReLU(c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.lin(x))


KDTREE_MIN_QUERIES = 256
"""CPU queries at or above this count go through a k-d tree (``scipy.spatial.cKDTree``) instead of a dense
distance matrix and ``topk``: the same neighbours (up to ties), 5-10x cheaper for the Langevin sampler's
512 grasps x anchors against 1024 points, where ``topk`` was a third of each model evaluation."""


def knn(query: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """(B, Q, k) indices of the ``k`` nearest ``points`` (B, N, 3) of each query (B, Q, 3), nearest first.

    Indices only (no gradient flows through them); everything downstream is symmetric in the neighbours'
    order, so the dense and the k-d tree paths give the same features up to float rounding."""
    k = min(k, points.shape[1])
    if query.device.type == "cpu" and query.shape[1] >= KDTREE_MIN_QUERIES and k > 1:
        from scipy.spatial import cKDTree

        q = query.detach().cpu().double().numpy()
        p = points.detach().cpu().double().numpy()
        out = [cKDTree(p[b]).query(q[b], k=k)[1] for b in range(p.shape[0])]
        return torch.from_numpy(np.stack(out)).to(torch.long)
    d = torch.cdist(query.detach(), points.detach())
    return d.topk(k, dim=-1, largest=False).indices


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """(B, Q, k, ...) rows of x (B, N, ...) at idx (B, Q, k)."""
    B, Q, k = idx.shape
    flat = idx.reshape(B, Q * k)
    out = torch.gather(x, 1, flat.view(B, Q * k, *([1] * (x.dim() - 2))).expand(B, Q * k, *x.shape[2:]))
    return out.view(B, Q, k, *x.shape[2:])


class SceneEncoder(nn.Module):
    """Equivariant per-point features and an equivariant frame of the scene, from centred points and labels."""

    def __init__(self, cfg: NetworkConfig):
        super().__init__()
        c = cfg.channels
        self.k = cfg.knn
        self.edge = VNBlock(4, c)  # one nonlinearity per edge; the rest runs per point (the edges dominate the cost)
        self.point = nn.Sequential(VNBlock(c, c), VNBlock(2 * c, c), VNBlock(c, c))
        self.frame = VNLinear(2 * c, 3)
        self.c = c

    def forward(self, x: torch.Tensor, label: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, N, 3) centred positions, label (B, N): (per-point features (B, N, C, 3), frame Z (B, 3, 3))."""
        idx = knn(x, x, self.k)
        xj = gather(x, idx)  # (B, N, k, 3)
        lj = gather(label[..., None], idx)  # (B, N, k, 1)
        xi = x[:, :, None, :].expand_as(xj)
        rel = xj - xi
        e = torch.stack([rel, xi, lj * rel, label[:, :, None, None] * xi], dim=-2)  # (B, N, k, 4, 3)
        f = self.point[0](self.edge(e).mean(2))  # (B, N, C, 3)
        g = f.mean(1, keepdim=True).expand_as(f)
        f = self.point[2](self.point[1](torch.cat([f, g], dim=-2)))
        pooled = torch.cat([f.mean(1), (label[..., None, None] * f).sum(1) / label.sum(1).clamp_min(1)[:, None, None]], dim=-2)
        Z = self.frame(pooled)  # (B, 3, 3): rows are three equivariant vectors
        return f, Z


def invariant(v: torch.Tensor, Z: torch.Tensor) -> torch.Tensor:
    """Coordinates (..., C, 3) of equivariant vectors v (B, ..., C, 3) in the scene's frame Z (B, 3, 3)."""
    Zs = Z.view(Z.shape[0], *([1] * (v.dim() - 3)), 3, 3)
    return v @ Zs.transpose(-1, -2)


def noise_embedding(sigma: torch.Tensor, n: int) -> torch.Tensor:
    """(..., n) sinusoidal features of log sigma."""
    freqs = torch.exp(torch.linspace(0.0, math.log(64.0), n // 2, dtype=sigma.dtype, device=sigma.device))
    s = torch.log(sigma.clamp_min(1e-6))[..., None] * freqs
    return torch.cat([torch.sin(s), torch.cos(s)], -1)


def gripper_anchors(width: torch.Tensor) -> torch.Tensor:
    """(..., K, 3) anchor points of the Franka hand in the grasp frame (z approach, y closing), for openings (...)."""
    half = (width / 2)[..., None]
    z = torch.tensor([-0.04, -0.02, 0.0, 0.01], dtype=width.dtype, device=width.device)  # finger: base to tip
    fingers = []
    for side in (-1.0, 1.0):
        for zz in z:
            fingers.append(torch.stack([torch.zeros_like(half[..., 0]), side * half[..., 0], zz.expand_as(half[..., 0])], -1))
    palm = torch.tensor([[0.0, -0.05, -0.055], [0.0, 0.05, -0.055], [0.0, 0.0, -0.055], [0.0, 0.0, -0.1]],
                        dtype=width.dtype, device=width.device)
    palm = palm.expand(*width.shape, 4, 3)
    return torch.cat([torch.stack(fingers, -2), palm], -2)


class GraspEnergyNet(nn.Module):
    """Logits (a_S, a_F) of grasps in a scene, and the signed distance of query points to the target."""

    def __init__(self, cfg: NetworkConfig = NetworkConfig()):
        super().__init__()
        self.cfg = cfg
        c, h = cfg.channels, cfg.hidden
        self.encoder = SceneEncoder(cfg)
        self.point_mlp = nn.Sequential(nn.Linear(3 * c + 1, h), nn.SiLU(), nn.Linear(h, h))
        self.local = nn.Linear(h + 3 + 1 + 1, h)  # pooled point features, offset in frame, distance, label
        self.radius = cfg.pool_radius
        self.anchor = nn.Sequential(nn.Linear(3 + 3 + h, h), nn.SiLU(), nn.Linear(h, h))
        self.noise = nn.Linear(cfg.noise_features, h)
        self.fuse = nn.Sequential(nn.SiLU(), nn.Linear(h, h), nn.SiLU(), nn.Linear(h, h))
        self.head = nn.Sequential(nn.Linear(h + 1, h), nn.SiLU(), nn.Linear(h, 2))
        self.sdf_head = nn.Sequential(nn.Linear(h + 3, h), nn.SiLU(), nn.Linear(h, 1))

    # -- scene ------------------------------------------------------------------------------------------------
    def encode(self, points: torch.Tensor) -> dict:
        """Scene features reused by every grasp and query of the scene."""
        label = points[..., 3]
        w = label.sum(1, keepdim=True).clamp_min(1)
        centre = (points[..., :3] * label[..., None]).sum(1) / w  # (B, 3) target centroid
        x = points[..., :3] - centre[:, None]
        f, Z = self.encoder(x, label)
        Z = Z / Z.norm(dim=-1, keepdim=True).clamp_min(EPS)
        inv = invariant(f, Z).flatten(-2)  # (B, N, 3C)
        h = self.point_mlp(torch.cat([inv, label[..., None]], -1))  # (B, N, hidden), once per scene
        return {"centre": centre, "x": x, "label": label, "Z": Z, "h": h}

    def _local(self, scene: dict, q: torch.Tensor) -> torch.Tensor:
        """(B, Q, hidden) features of centred query points q (B, Q, 3): the point features of the ``pool_knn``
        nearest scene points averaged with Gaussian weights (length scale ``pool_radius``), and where those
        points lie (weighted offset in the scene frame, distance to the nearest, weighted label). Smooth in q
        and linear in the point features, so cheap per query."""
        x = scene["x"]
        B, N = x.shape[:2]
        idx = knn(q, x, self.cfg.pool_knn)
        flat = (idx + N * torch.arange(B, device=idx.device)[:, None, None]).reshape(-1)
        xj = x.reshape(B * N, 3).index_select(0, flat).view(*idx.shape, 3)
        off = xj - q[:, :, None, :]  # (B, Q, k, 3)
        d2 = (off * off).sum(-1)
        w = torch.softmax(-d2 / (2 * self.radius ** 2), -1)  # (B, Q, k)
        pooled = pool(w, scene["h"], idx)  # compiled for a fixed scene, else the PyTorch gather + product
        offz = invariant((w[..., None, :] @ off)[..., 0, :][..., None, :], scene["Z"])[..., 0, :] / self.radius
        dist = d2.min(-1).values.clamp_min(1e-12).sqrt()[..., None] / self.radius
        lab = (w * scene["label"].reshape(-1).index_select(0, flat).view(idx.shape)).sum(-1, keepdim=True)
        return self.local(torch.cat([pooled, offz, dist, lab], -1))

    # -- grasps -----------------------------------------------------------------------------------------------
    def logits(self, scene: dict, T: torch.Tensor, width: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
        """(B, G, 2) logits (a_S, a_F) of grasps T (B, G, 4, 4) with openings (B, G) at noise levels sigma."""
        B, G = T.shape[:2]
        A = gripper_anchors(width)  # (B, G, K, 3)
        K = A.shape[-2]
        a = (T[:, :, None, :3, :3] @ A[..., None])[..., 0] + T[:, :, None, :3, 3] - scene["centre"][:, None, None]
        loc = self._local(scene, a.reshape(B, G * K, 3)).view(B, G, K, -1)
        az = invariant(a[..., None, :], scene["Z"])[..., 0, :]
        emb = torch.cat([az / 0.1, A / 0.1, loc], -1)
        sig = torch.as_tensor(sigma, dtype=T.dtype, device=T.device).expand(B, G)
        h = self.anchor(emb) + self.noise(noise_embedding(sig, self.cfg.noise_features))[:, :, None]
        h = self.fuse(h).max(2).values  # PointNet over the anchors
        return self.head(torch.cat([h, width[..., None] / 0.08], -1))

    def sdf(self, scene: dict, q_world: torch.Tensor) -> torch.Tensor:
        """(B, Q) predicted signed distance (m) of world points q (B, Q, 3) to the target."""
        q = q_world - scene["centre"][:, None]
        qz = invariant(q[..., None, :], scene["Z"])[..., 0, :]
        return self.sdf_head(torch.cat([self._local(scene, q), qz], -1))[..., 0] * 0.05
