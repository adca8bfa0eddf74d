"""The calibrated grasp energy model: network logits -> probabilities and energies, with a learnable temperature.

    p_S = e^{a_S / T} / (e^{a_S / T} + e^{a_F / T} + 2),   p_F = e^{a_F / T} / (e^{a_S / T} + e^{a_F / T} + 2)
    E_S = -log p_S,  E_F = -log p_F

This is the paper's unnormalised form (the "+ 2" leaves room for neither outcome, which it found better
than a softmax). The temperature T = exp(log_temperature) divides the logits; it is a parameter of the
module, so it is in ``model.parameters()`` and the optimiser trains it (a reference implementation left it
out of the optimiser, so it never moved). ``learn_temperature=False`` freezes it at 1 (the ablation).
"""
from __future__ import annotations

import torch
from torch import nn

from . import se3
from .network import GraspEnergyNet, NetworkConfig

TWO = 2.0


class GraspEnergyModel(nn.Module):
    """Network + temperature; probabilities, energies and their gradients on SE(3)."""

    def __init__(self, net_cfg: NetworkConfig = NetworkConfig(), learn_temperature: bool = True, dual: bool = True):
        super().__init__()
        self.net = GraspEnergyNet(net_cfg)
        self.log_temperature = nn.Parameter(torch.zeros(()), requires_grad=learn_temperature)
        self.dual = dual
        """False: one energy only (E_S), trained on successes alone (the SE(3)-DiffusionFields ablation)."""
        self.calibration_temperature: float | None = None
        """If set, the temperature of the *reported* probabilities (:meth:`calibrated_log_probs`), fitted on
        executed grasps (``experiments/calibrate_ebm/calibrate_ebm.py``); the energy (sampling) keeps ``temperature``."""
        self.output_calibrator = None
        """If set, a :class:`~policies.grasping.ebm.calibrators.Calibrator` (checkpoint ``meta["calibrator"]``) that
        the policy applies to the reported p_S after ranking (the ranking, and so the executed grasp, is unchanged)."""

    @property
    def temperature(self) -> torch.Tensor:
        return self.log_temperature.exp()

    def encode(self, points: torch.Tensor) -> dict:
        return self.net.encode(points)

    def log_probs(self, scene: dict, T: torch.Tensor, width: torch.Tensor, sigma) -> tuple[torch.Tensor, torch.Tensor]:
        """(log p_S, log p_F), each (B, G)."""
        a = self.net.logits(scene, T, width, sigma) / self.temperature
        z = torch.logsumexp(torch.cat([a, torch.full_like(a[..., :1], float(torch.log(torch.tensor(TWO))))], -1), -1)
        return a[..., 0] - z, a[..., 1] - z

    def calibrated_log_probs(self, scene: dict, T: torch.Tensor, width: torch.Tensor, sigma) -> tuple[torch.Tensor, torch.Tensor]:
        """(log p_S, log p_F) at the calibration temperature when one is set, else :meth:`log_probs`."""
        if self.calibration_temperature is None:
            return self.log_probs(scene, T, width, sigma)
        a = self.net.logits(scene, T, width, sigma) / self.calibration_temperature
        z = torch.logsumexp(torch.cat([a, torch.full_like(a[..., :1], float(torch.log(torch.tensor(TWO))))], -1), -1)
        return a[..., 0] - z, a[..., 1] - z

    def probabilities(self, scene: dict, T: torch.Tensor, width: torch.Tensor, sigma) -> tuple[torch.Tensor, torch.Tensor]:
        """(p_S, p_F), each (B, G)."""
        ls, lf = self.log_probs(scene, T, width, sigma)
        return ls.exp(), lf.exp()

    def energies(self, scene: dict, T: torch.Tensor, width: torch.Tensor, sigma) -> tuple[torch.Tensor, torch.Tensor]:
        """(E_S, E_F) = (-log p_S, -log p_F), each (B, G)."""
        ls, lf = self.log_probs(scene, T, width, sigma)
        return -ls, -lf

    def energy_and_grad(self, scene: dict, T: torch.Tensor, width: torch.Tensor, sigma, which: int = 0,
                        translation_scale: float = 0.1, create_graph: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """E (B, G) (``which``: 0 for E_S, 1 for E_F) and its twist gradient (B, G, 6); see :func:`twist_gradient`."""
        return twist_gradient(lambda Tp: self.energies(scene, Tp, width, sigma)[which], T, translation_scale, create_graph)


def twist_gradient(energy, T: torch.Tensor, translation_scale: float = 0.1,
                   create_graph: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """``energy(T)`` (...) and its gradient (..., 6) with respect to a right perturbation ``T exp(xi)`` at xi = 0.

    The twist coordinates are scaled, ``xi = [translation_scale * u_v, u_w]``, and the gradient is dE/du, so a
    noise of one sigma moves ``translation_scale * sigma`` metres and turns ``sigma`` radians alike.
    """
    u = torch.zeros((*T.shape[:-2], 6), dtype=T.dtype, device=T.device, requires_grad=True)
    scale = torch.tensor([translation_scale] * 3 + [1.0] * 3, dtype=T.dtype, device=T.device)
    E = energy(T @ se3.exp(u * scale))
    (g,) = torch.autograd.grad(E.sum(), u, create_graph=create_graph)
    return E, g
