"""The ``ebm`` grasp policy: views (or the model's input points) in, grasps sampled by annealed Langevin
dynamics on E_S, ranked by p_S, the env's grasp action out with p_S alongside."""
from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import fields
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from activegrasp_assets import asset_path

from activegrasp_env.point_sets import model_input_points
from activegrasp_env.types import RGBDView

from ..base import GraspPolicy, empty_grasps
from ..centring import CentringConfig, centre_grasps, demoted, nearby_points
from ..contact import ContactCheckConfig, observed_surface, over_cone
from ..robust import RobustConfig, robust_scores
from . import se3
from .checkpoint import file_sha256, read_checkpoint
from .model import GraspEnergyModel
from .network import NetworkConfig
from .sampler import SamplerConfig, initial_grasps, langevin

ASSETS = asset_path("models")
DEFAULT_CHECKPOINT = ASSETS / "ebm.pt"
"""The shipped checkpoint (see ``assets/models/MODEL_CARD.md``)."""


def split_points(views: Sequence[RGBDView]) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) of the target and of everything else, over all ``views`` (by the target masks)."""
    tgt = np.concatenate([v.points_world(np.asarray(v.target_mask, bool)) for v in views])
    bg = np.concatenate([v.points_world(~np.asarray(v.target_mask, bool)) for v in views])
    return tgt, bg


def model_points(views: Sequence[RGBDView]) -> np.ndarray:
    """The grasp model's input points (1024, 4) from views: the rule :meth:`EBMGraspPolicy.predict` uses."""
    return model_input_points(*split_points(views))


def load_model(path: str | os.PathLike = DEFAULT_CHECKPOINT) -> GraspEnergyModel:
    """A model with the checkpoint's network config and weights (``weights_only=True``), in eval mode."""
    state = read_checkpoint(path)
    names = {f.name for f in fields(NetworkConfig)}
    cfg_dict = dict(state["network_config"])
    unknown = set(cfg_dict) - names
    if unknown:
        raise ValueError(f"{path}: unknown network settings {sorted(unknown)}; this version knows {sorted(names)}")
    meta = state.get("meta", {}) if isinstance(state.get("meta"), dict) else {}
    train = meta.get("train", {}) if isinstance(meta.get("train"), dict) else {}
    model = GraspEnergyModel(NetworkConfig(**cfg_dict), learn_temperature=bool(train.get("learn_temperature", True)),
                             dual=bool(train.get("dual", True)))
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as e:
        raise ValueError(f"{path}: weights do not fit the network {cfg_dict} ({e})") from e
    cal = meta.get("calibration_temperature")
    if cal is not None:
        if not (isinstance(cal, (int, float)) and cal > 0):
            raise ValueError(f"{path}: calibration_temperature must be a positive number, got {cal!r}")
        model.calibration_temperature = float(cal)
    if meta.get("calibrator") is not None:
        from .calibrators import Calibrator

        try:
            model.output_calibrator = Calibrator.from_dict(meta["calibrator"])
        except (ValueError, TypeError) as e:
            raise ValueError(f"{path}: meta['calibrator'] is not a calibrator ({e})") from None
    return model.eval()


class EBMGraspPolicy(GraspPolicy):
    """Grasps sampled from the calibrated energy model and ranked by their predicted success probability."""

    name = "ebm"

    def __init__(self, checkpoint: str | os.PathLike | GraspEnergyModel = DEFAULT_CHECKPOINT,
                 sampler: SamplerConfig | None = None, threads: int | None = None,
                 energy_temperature: float | None = None, centring: "CentringConfig | bool | None" = None,
                 contact_check: "ContactCheckConfig | bool | None" = None,
                 robust: "RobustConfig | bool | None" = None):
        """``centring``: move the sampled grasps to the middle of the target points between their fingers before
        ranking (:mod:`policies.grasping.centring`; ``True`` for its defaults; p_S is the model's for the moved
        grasps). ``energy_temperature``: sample from E_S at this temperature instead of the checkpoint's (a lower one
        concentrates the Langevin chains on the energy's modes; the reported, calibrated p_S does not change,
        see ``ebm-sharp`` in docs/ebm.md). A given model is copied before its temperature is changed.
        ``contact_check``: rank the grasps whose contact angle on the observed target surface is outside the
        friction cone after the others (:mod:`policies.grasping.contact`; ``True`` for its defaults; grasp policy
        ``ebm-cone``). ``robust``: rank the best grasps by their p_S averaged over small pose errors
        (:mod:`policies.grasping.robust`; ``True`` for its defaults; grasp policy ``ebm-v2-robust``). The p_S of
        every grasp stays the model's."""
        model = checkpoint if isinstance(checkpoint, GraspEnergyModel) else load_model(checkpoint)
        self.checkpoint_sha256 = None if isinstance(checkpoint, GraspEnergyModel) else file_sha256(checkpoint)
        """SHA-256 of the checkpoint file the model was read from (None for a model passed in): which file made a
        benchmark record (``grasp_model_sha256``), whatever name the registry gave it."""
        if energy_temperature is not None:
            t = energy_temperature
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t <= 0:
                raise ValueError(f"energy_temperature must be a finite number > 0 (or None for the checkpoint's), got {t!r}")
            model = copy.deepcopy(model)
            with torch.no_grad():
                model.log_temperature.fill_(math.log(float(t)))
        if centring is True:
            centring = CentringConfig()
        if centring is not None and centring is not False and not isinstance(centring, CentringConfig):
            raise TypeError(f"centring must be a CentringConfig, True, False or None, got {type(centring).__name__}")
        self.centring = centring or None
        if contact_check is True:
            contact_check = ContactCheckConfig()
        if contact_check is not None and contact_check is not False and not isinstance(contact_check, ContactCheckConfig):
            raise TypeError(f"contact_check must be a ContactCheckConfig, True, False or None, got {type(contact_check).__name__}")
        self.contact_check = contact_check or None
        if robust is True:
            robust = RobustConfig()
        if robust is not None and robust is not False and not isinstance(robust, RobustConfig):
            raise TypeError(f"robust must be a RobustConfig, True, False or None, got {type(robust).__name__}")
        self.robust = robust or None
        self.model = model
        self.energy_temperature = energy_temperature
        self.sampler = sampler or SamplerConfig()
        self.threads = threads
        self.last_timings: dict = {}

    def __call__(self, views: Sequence[RGBDView], max_grasps: int = 16, seed: int | None = None) -> np.ndarray:
        return self.predict(views, max_grasps, seed)[0]

    def predict(self, views: Sequence[RGBDView], max_grasps: int = 16, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(max_grasps, 8) grasps ranked by p_S and their p_S (NaN-padded when the target is not seen)."""
        if isinstance(views, RGBDView):
            views = [views]
        if not views:
            return empty_grasps(max_grasps), np.full(max_grasps, np.nan)
        tgt, bg = split_points(views)
        if len(tgt) == 0:
            return empty_grasps(max_grasps), np.full(max_grasps, np.nan)
        dense = None
        if self.centring is not None and self.centring.demote_collisions:
            dense = nearby_points(np.concatenate([tgt, bg]), tgt.mean(0), self.centring)
        surface = observed_surface(views, self.contact_check) if self.contact_check is not None else None
        return self.from_points(model_input_points(tgt, bg), max_grasps, seed, dense, surface)

    @torch.no_grad()
    def score(self, points: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        """p_S (G,) of grasp rows (G, 8) in a scene of model input points (1024, 4), at the smallest noise level
        (the calibrated probability when the model has a calibration temperature)."""
        from .losses import sigma_of

        pts = torch.as_tensor(np.asarray(points, np.float32))[None]
        T, w = se3.rows_to_poses(torch.as_tensor(np.asarray(grasps, np.float32))[None])
        scene = self.model.encode(pts)
        return self.model.calibrated_log_probs(scene, T, w, float(sigma_of(self.sampler.k_min)))[0][0].exp().numpy()

    def _demote(self, order: torch.Tensor, sampled: torch.Tensor, moved: torch.Tensor, width: torch.Tensor,
                obstacles: torch.Tensor, max_grasps: int, chunk: int = 64) -> torch.Tensor:
        """``order`` (best first) with the demoted grasps (:func:`~policies.grasping.centring.demoted`) after the
        others, and how many lead it undemoted. Checked a chunk at a time down the ranking until ``max_grasps``
        grasps pass: the first ``max_grasps`` of the result are those of checking every grasp, at a fraction of
        the cost."""
        keep, low = [], []
        for i in range(0, len(order), chunk):
            idx = order[i:i + chunk]
            bad = demoted(sampled[idx], moved[idx], width[idx], obstacles, self.centring)
            keep.append(idx[~bad])
            low.append(idx[bad])
            if sum(len(k) for k in keep) >= max_grasps:
                kept = sum(len(k) for k in keep)
                return torch.cat(keep + low + [order[i + chunk:]]), kept
        return torch.cat(keep + low), sum(len(k) for k in keep)

    def _demote_cone(self, order: torch.Tensor, T: torch.Tensor, width: torch.Tensor,
                     surface: tuple[np.ndarray, np.ndarray], max_grasps: int, first: int, chunk: int = 32) -> torch.Tensor:
        """``order`` with the grasps over the friction cone (:func:`~policies.grasping.contact.over_cone`) among its
        first ``first`` (those centring kept) moved behind the others of those ``first``. Checked a chunk at a
        time until ``max_grasps`` pass, so the first ``max_grasps`` are those of checking every grasp."""
        head, tail = order[:first], order[first:]
        keep, low = [], []
        for i in range(0, len(head), chunk):
            idx = head[i:i + chunk]
            bad = torch.as_tensor(over_cone(T[idx].double().numpy(), width[idx].double().numpy(), surface,
                                            self.contact_check))
            keep.append(idx[~bad])
            low.append(idx[bad])
            if sum(len(k) for k in keep) >= max_grasps:
                return torch.cat(keep + low + [head[i + chunk:], tail])
        return torch.cat(keep + low + [tail])

    def from_points(self, points: np.ndarray, max_grasps: int = 16, seed: int | None = None,
                    obstacle_points: np.ndarray | None = None,
                    surface: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Sample, rank and return the best ``max_grasps`` (rows, p_S) for model input points (1024, 4).
        ``obstacle_points`` (M, 3): the denser cloud centring checks the moved fingers against (default: the
        input points; :meth:`predict` passes the views' points near the target). ``surface`` (points, normals):
        the observed target surface ``contact_check`` measures on (:meth:`predict` passes the views'; default:
        the input's target points, normals turned away from their centroid)."""
        from .losses import sigma_of

        old = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(self.threads)
        try:
            t0 = time.perf_counter()
            gen = torch.Generator().manual_seed(0 if seed is None else int(seed))
            pts = torch.as_tensor(np.asarray(points, np.float32))[None]
            scene = self.model.encode(pts)
            T = initial_grasps(pts, self.sampler.num_grasps, self.sampler, gen)
            t1 = time.perf_counter()
            T = langevin(self.model, scene, T, self.sampler, gen)
            t2 = time.perf_counter()
            with torch.no_grad():
                w = torch.full(T.shape[:2], self.sampler.width)
                sampled = T
                if self.centring is not None:
                    T = centre_grasps(T[0], w[0], pts[0, pts[0, :, 3] > 0.5, :3], self.centring)[None]
                p = self.model.calibrated_log_probs(scene, T, w, float(sigma_of(self.sampler.k_min)))[0][0].exp()
                rows = se3.poses_to_rows(T[0], w[0])
                order = torch.argsort(p, descending=True, stable=True)
                order = order[inside_action_bounds(rows)[order]]  # the env rejects an action with a row outside them
                if self.robust is not None and len(order):
                    head = order[: self.robust.top]
                    sigma = float(sigma_of(self.sampler.k_min))
                    r = robust_scores(lambda P: self.model.calibrated_log_probs(
                        scene, P[None], torch.full((1, len(P)), self.sampler.width), sigma)[0][0].exp(),
                        T[0, head], self.robust, gen)
                    order = torch.cat([head[torch.argsort(r, descending=True, stable=True)], order[self.robust.top:]])
                kept = len(order)
                if self.centring is not None and self.centring.demote_collisions:
                    obst = pts[0, :, :3] if obstacle_points is None else torch.as_tensor(np.asarray(obstacle_points, np.float32))
                    order, kept = self._demote(order, sampled[0], T[0], w[0], obst, max_grasps)
                if self.contact_check is not None:
                    if surface is None:
                        surface = _input_surface(points, self.contact_check)
                    order = self._demote_cone(order, T[0], w[0], surface, max_grasps, kept)
                order = order[:max_grasps]
            out, prob = empty_grasps(max_grasps), np.full(max_grasps, np.nan)
            out[: len(order)] = rows[order].double().numpy()
            prob[: len(order)] = p[order].double().numpy()
            if self.model.output_calibrator is not None:  # after ranking: the order stays the model's
                prob[: len(order)] = self.model.output_calibrator(prob[: len(order)])
            self.last_timings = {"encode_s": t1 - t0, "langevin_s": t2 - t1, "rank_s": time.perf_counter() - t2}
            return out, prob
        finally:
            torch.set_num_threads(old)


def _input_surface(points: np.ndarray, cfg: ContactCheckConfig) -> tuple[np.ndarray, np.ndarray]:
    """The target rows of model input points (1024, 4) with PCA normals turned away from their centroid: the
    contact check's surface when no views are given (sparser than the views', so a coarser check)."""
    from policies.perception.pointcloud import estimate_normals

    tgt = np.asarray(points, np.float64)
    tgt = tgt[tgt[:, 3] > 0.5, :3]
    if len(tgt) < 3:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return tgt, estimate_normals(tgt, tgt - tgt.mean(0), cfg.neighbours)


def inside_action_bounds(rows: torch.Tensor) -> torch.Tensor:
    """(G,) bool: grasp rows (G, 8) within the env's action-space bounds (``activegrasp_env.actions.GRASP_LOW`` /
    ``GRASP_HIGH``). A sampled grasp can drift below the table (z < -0.1 m) or, after centring, out of reach; such
    a row would make the whole grasp list an invalid action, so it is left out of the ranking."""
    from activegrasp_env.actions import GRASP_HIGH, GRASP_LOW

    low = torch.as_tensor(GRASP_LOW, dtype=rows.dtype)
    high = torch.as_tensor(GRASP_HIGH, dtype=rows.dtype)
    return ((rows >= low) & (rows <= high)).all(dim=1)
