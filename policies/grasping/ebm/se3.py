"""SE(3) in torch: the exponential and logarithm maps, grasp rows <-> 4x4 poses, right perturbations.

Twists are 6-vectors ``xi = [v, w]`` (translation part first, metres; rotation part, radians), and a pose
is perturbed on the right, in the grasp's own frame: ``g exp(xi)``. Everything is batched over leading
dimensions and differentiable (series expansions near zero keep the gradients finite).
"""
from __future__ import annotations

import torch


def hat(w: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) skew-symmetric matrices of (..., 3) vectors."""
    z = torch.zeros_like(w[..., 0])
    return torch.stack([
        torch.stack([z, -w[..., 2], w[..., 1]], -1),
        torch.stack([w[..., 2], z, -w[..., 0]], -1),
        torch.stack([-w[..., 1], w[..., 0], z], -1),
    ], -2)


def _coefficients(theta2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3 as functions of t^2, stable near 0."""
    small = theta2 < 1e-6
    t2 = torch.where(small, torch.ones_like(theta2), theta2)
    t = t2.sqrt()
    A = torch.where(small, 1 - theta2 / 6 + theta2 ** 2 / 120, torch.sin(t) / t)
    B = torch.where(small, 0.5 - theta2 / 24 + theta2 ** 2 / 720, (1 - torch.cos(t)) / t2)
    C = torch.where(small, 1.0 / 6 - theta2 / 120 + theta2 ** 2 / 5040, (t - torch.sin(t)) / (t2 * t))
    return A, B, C


def exp(xi: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) poses exp(xi) of (..., 6) twists."""
    v, w = xi[..., :3], xi[..., 3:]
    W = hat(w)
    A, B, C = _coefficients((w * w).sum(-1))
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand(W.shape)
    W2 = W @ W
    R = eye + A[..., None, None] * W + B[..., None, None] * W2
    V = eye + B[..., None, None] * W + C[..., None, None] * W2
    T = torch.zeros((*xi.shape[:-1], 4, 4), dtype=xi.dtype, device=xi.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = (V @ v[..., None])[..., 0]
    T[..., 3, 3] = 1.0
    return T


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors of (..., 3, 3) rotations (angles in [0, pi])."""
    cos = ((R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1) / 2).clamp(-1 + 1e-7, 1 - 1e-7)
    theta = torch.acos(cos)
    vee = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin = torch.sin(theta)
    near_pi = theta > 3.1
    factor = torch.where(theta < 1e-4, 0.5 + theta ** 2 / 12, theta / (2 * torch.where(sin.abs() < 1e-9, torch.ones_like(sin), sin)))
    w = factor[..., None] * vee
    if near_pi.any():  # axis from the symmetric part when sin(theta) ~ 0
        S = (R + R.transpose(-1, -2)) / 2 - cos[..., None, None] * torch.eye(3, dtype=R.dtype, device=R.device)
        diag = torch.diagonal(S, dim1=-2, dim2=-1).clamp_min(0).sqrt()
        k = torch.argmax(diag, -1, keepdim=True)
        col = torch.gather(S, -1, k[..., None].expand(*S.shape[:-1], 1))[..., 0]
        axis = col / col.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        axis = axis * torch.sign((axis * vee).sum(-1, keepdim=True) + 1e-12)
        w = torch.where(near_pi[..., None], axis * theta[..., None], w)
    return w


def log(T: torch.Tensor) -> torch.Tensor:
    """(..., 6) twists of (..., 4, 4) poses (the inverse of :func:`exp` for rotation angles < pi)."""
    w = so3_log(T[..., :3, :3])
    W = hat(w)
    theta2 = (w * w).sum(-1)
    A, B, _ = _coefficients(theta2)
    small = theta2 < 1e-6
    # V^-1 = I - W/2 + (1 - A / (2B)) / theta^2 W^2
    D = torch.where(small, 1.0 / 12 + theta2 / 720, (1 - A / (2 * B)) / torch.where(small, torch.ones_like(theta2), theta2))
    eye = torch.eye(3, dtype=T.dtype, device=T.device).expand(W.shape)
    Vinv = eye - 0.5 * W + D[..., None, None] * (W @ W)
    v = (Vinv @ T[..., :3, 3:4])[..., 0]
    return torch.cat([v, w], -1)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations of (..., 4) quaternions ``(x, y, z, w)`` (normalised first)."""
    q = q / q.norm(dim=-1, keepdim=True)
    x, y, z, w = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        torch.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        torch.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(R: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternions ``(x, y, z, w)`` with w >= 0 of (..., 3, 3) rotations."""
    m = R
    t = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = torch.stack([
        torch.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1], 1 + t], -1),
        torch.stack([1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] - m[..., 1, 2]], -1),
        torch.stack([m[..., 0, 1] + m[..., 1, 0], 1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1], m[..., 0, 2] - m[..., 2, 0]], -1),
        torch.stack([m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2], m[..., 1, 0] - m[..., 0, 1]], -1),
    ], -2)  # (..., 4 candidates, 4); candidate i is proportional to q with its i-th pivot largest
    diag = torch.stack([t, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    k = torch.argmax(diag, -1)
    q = torch.gather(cands, -2, k[..., None, None].expand(*k.shape, 1, 4))[..., 0, :]
    q = q / q.norm(dim=-1, keepdim=True)
    return q * torch.where(q[..., 3:] < 0, -1.0, 1.0)


def rows_to_poses(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(poses (..., 4, 4), widths (...)) of grasp rows ``[x y z qx qy qz qw width]``."""
    T = torch.zeros((*rows.shape[:-1], 4, 4), dtype=rows.dtype, device=rows.device)
    T[..., :3, :3] = quat_to_matrix(rows[..., 3:7])
    T[..., :3, 3] = rows[..., :3]
    T[..., 3, 3] = 1.0
    return T, rows[..., 7]


def poses_to_rows(T: torch.Tensor, width: torch.Tensor) -> torch.Tensor:
    """Grasp rows of (..., 4, 4) poses and (...) widths."""
    return torch.cat([T[..., :3, 3], matrix_to_quat(T[..., :3, :3]), width[..., None]], -1)
