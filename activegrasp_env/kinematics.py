"""Batched forward and inverse kinematics of the Franka Panda with pytorch-kinematics."""
from __future__ import annotations

import contextlib
import io
import logging
from dataclasses import dataclass

import numpy as np
import pytorch_kinematics as pk
import torch

from .paths import panda_urdf
from .threads import torch_threads

ARM_JOINTS = 7
HOME_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""The 'ready' configuration of the Panda."""


@dataclass
class IKResult:
    """Solutions of a batch of IK problems."""

    q: np.ndarray
    """(N, 7) joint configurations (undefined where ``ok`` is False)."""
    ok: np.ndarray
    """(N,) bool, True where a solution within tolerance and joint limits was found."""


class PandaKinematics:
    """FK and batched, deterministic IK of the Panda's ``panda_hand`` frame in the robot base frame."""

    def __init__(self, retries: int = 24, iterations: int = 60, pos_tol: float = 1e-3, rot_tol: float = 1e-2):
        logging.getLogger("urdf_parser_py").setLevel(logging.ERROR)
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            chain = pk.build_serial_chain_from_urdf(panda_urdf().read_bytes(), "panda_hand")
        self.chain = chain.to(dtype=torch.float64)
        self.low = self.chain.low.numpy().copy()
        self.high = self.chain.high.numpy().copy()
        self.retries = retries
        self.iterations = iterations
        self.pos_tol = pos_tol
        self.rot_tol = rot_tol
        # Fixed, seeded random restarts: IK results never depend on global RNG state.
        rng = np.random.default_rng(12345)
        margin = 0.05 * (self.high - self.low)
        self._random_restarts = rng.uniform(self.low + margin, self.high - margin, size=(max(retries - 2, 0), 7))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) base-from-hand transforms of (N, 7) configurations."""
        qt = torch.as_tensor(np.atleast_2d(q), dtype=torch.float64)
        return self.chain.forward_kinematics(qt).get_matrix().numpy()

    def within_limits(self, q: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """(N,) bool: configurations inside the joint limits."""
        q = np.atleast_2d(q)
        return np.all((q >= self.low - tol) & (q <= self.high + tol), axis=1)

    def ik(
        self,
        targets: np.ndarray,
        q_current: np.ndarray,
        retries: int | None = None,
        enforce_limits: bool = True,
        limit_margin: float = 0.0,
    ) -> IKResult:
        """Solve IK for (N, 4, 4) base-from-hand targets; among converged restarts prefer the one closest to q_current.

        ``retries`` (default: the configured number) restarts are tried per target: the current configuration,
        home, then fixed seeded random ones; one restart suffices for short Cartesian steps. A solution counts
        only inside the joint limits shrunk by ``limit_margin`` radians (when ``enforce_limits``).
        """
        qs, conv, q_current = self._solve(targets, q_current, retries, enforce_limits, limit_margin)
        n = qs.shape[0]
        if n == 0:
            return IKResult(np.zeros((0, 7)), np.zeros(0, dtype=bool))
        dist = np.abs(qs - q_current).sum(axis=-1)
        dist[~conv] = np.inf
        best = np.argmin(dist, axis=1)
        q = qs[np.arange(n), best]
        return IKResult(q=q, ok=np.isfinite(dist[np.arange(n), best]))

    def ik_solutions(self, target: np.ndarray, q_current: np.ndarray, limit_margin: float = 0.0, distinct: float = 0.1) -> np.ndarray:
        """(S, 7) distinct IK solutions of one base-from-hand target, closest to ``q_current`` first (S may be 0).

        Solutions closer than ``distinct`` radians (max over joints) to an earlier one are dropped.
        """
        qs, conv, q_current = self._solve(np.asarray(target)[None], q_current, None, True, limit_margin)
        if qs.shape[0] == 0:
            return np.zeros((0, 7))
        sols = qs[0][conv[0]]
        sols = sols[np.argsort(np.abs(sols - q_current).sum(axis=1), kind="stable")]
        keep: list[np.ndarray] = []
        for q in sols:
            if all(np.abs(q - k).max() > distinct for k in keep):
                keep.append(q)
        return np.array(keep).reshape(-1, 7)

    def _solve(self, targets, q_current, retries, enforce_limits, limit_margin):
        """All restarts' solutions (N, R, 7), their verified convergence (N, R) and the current q."""
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 4, 4)
        n = targets.shape[0]
        q_current = np.asarray(q_current, dtype=np.float64).reshape(7)
        if n == 0:
            return np.zeros((0, 1, 7)), np.zeros((0, 1), dtype=bool), q_current
        restarts = np.vstack([q_current, HOME_Q, self._random_restarts])[: retries or self.retries]
        solver = pk.PseudoInverseIK(
            self.chain,
            retry_configs=torch.as_tensor(restarts),
            joint_limits=torch.as_tensor(np.stack([self.low, self.high], axis=1)),
            max_iterations=self.iterations,
            pos_tolerance=self.pos_tol,
            rot_tolerance=self.rot_tol,
            early_stopping_any_converged=False,
            early_stopping_no_improvement="all",
            enforce_joint_limits=enforce_limits,
        )
        with torch_threads(1):  # many tiny batched ops: threads only add overhead (and fight the simulator)
            sol = solver.solve(pk.Transform3d(matrix=torch.as_tensor(targets), dtype=torch.float64))
        qs = sol.solutions.numpy()  # (N, R, 7)
        conv = sol.converged.numpy().copy()  # (N, R)
        if enforce_limits:
            conv &= self.within_limits(qs.reshape(-1, 7), tol=-limit_margin).reshape(conv.shape)
        # Verify with our own FK (the solver's flags are per its last iterate).
        T = self.fk(qs.reshape(-1, 7)).reshape(n, -1, 4, 4)
        pos_err = np.linalg.norm(T[..., :3, 3] - targets[:, None, :3, 3], axis=-1)
        rel = np.einsum("nrji,njk->nrik", T[..., :3, :3], targets[:, :3, :3])
        ang = np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))
        conv &= (pos_err < 2 * self.pos_tol) & (ang < 2 * self.rot_tol)
        return qs, conv, q_current
