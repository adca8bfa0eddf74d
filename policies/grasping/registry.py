"""Grasp policies by name: ``make_grasp_policy("ebm")``, or a user class by import path ``"pkg.mod:Class"``.

Built-in names (resolved lazily: importing this module imports neither torch nor the grasp model):

=====================  =====================================================  ==========================================
name                   what                                                   needs
=====================  =====================================================  ==========================================
``antipodal``          :class:`~policies.grasping.antipodal.AntipodalGraspPolicy`  nothing (geometric baseline)
``ebm``                :class:`~policies.grasping.ebm.policy.EBMGraspPolicy`  ``assets/models/ebm.pt`` (the calibrated model)
``ebm-uncalibrated``   ``EBMGraspPolicy`` on the uncalibrated checkpoint     ``assets/models/ebm_uncalibrated.pt``
``ebm-ycbcal``         ``EBMGraspPolicy``, p_S calibrated on YCB grasps        ``assets/models/ebm_ycbcal.pt``
``ebm-centred``        ``EBMGraspPolicy(centring=True)``: ``ebm``'s samples     ``assets/models/ebm.pt``
                       centred on the target points between the fingers
                       (:mod:`policies.grasping.centring`)
``ebm-cone``           ``ebm-centred`` with the friction-cone check: grasps   ``assets/models/ebm.pt``
                       whose observed contact angle is past atan(0.9) rank
                       last (:mod:`policies.grasping.contact`)
``ebm-v2``             ``EBMGraspPolicy`` on grasp model v2 (``ebm.pt``        ``assets/models/ebm_v2.pt``
                       trained on with round 1 of on-policy mining; issue 32)
``ebm-v2-centred``     ``ebm-v2`` with centring                                ``assets/models/ebm_v2.pt``
``ebm-v2r2``           ``EBMGraspPolicy`` on grasp model v2, round 2           ``assets/models/ebm_v2r2.pt``
                       (``ebm_v2.pt`` trained on with its own mined grasps;
                       p_S through a Platt calibrator fitted on executed
                       grasps in training-object clutter)
``ebm-v2r2-centred``   ``ebm-v2r2`` with centring                              ``assets/models/ebm_v2r2.pt``
``ebm-v2cal``          ``EBMGraspPolicy`` on grasp model v2 with p_S through  ``assets/models/ebm_v2cal.pt``
                       a Platt calibrator fitted on v2's executed grasps in
                       training-object clutter (the same weights and ranking)
``ebm-v2cal-centred``  ``ebm-v2cal`` with centring                             ``assets/models/ebm_v2cal.pt``
``ebm-v2-robust``      ``ebm-v2-centred``, its best 64 grasps ranked by p_S     ``assets/models/ebm_v2.pt``
                       averaged over small pose errors
                       (:mod:`policies.grasping.robust`)
=====================  =====================================================  ==========================================

A missing checkpoint is a ``FileNotFoundError`` that names the file. Add a policy in one file and either
register it (``register_grasp_policy("mine", MyPolicy)``) or pass its import path
(``make_grasp_policy("my_pkg.my_mod:MyPolicy", some_option=3)``); the benchmark runner then takes it by that
string (method ``random+my_pkg.my_mod:MyPolicy``). Every class must subclass
:class:`~policies.grasping.base.GraspPolicy`. Unknown names raise a ``ValueError`` with a "did you mean"
suggestion and the allowed names (the same rules as :mod:`policies.views.registry`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from activegrasp_assets import asset_path

from ..registry import Entry, Registry
from .base import GraspPolicy

MODELS_DIR = asset_path("models")
"""Where the shipped checkpoints live."""
_EBM = "policies.grasping.ebm.policy:EBMGraspPolicy"


class GraspPolicyNotFoundError(ValueError):
    """An unknown grasp-policy name, or an import path that does not lead to a class."""


GRASP_POLICIES: Registry[GraspPolicy] = Registry(
    kind="grasp policy", short="grasp policy", base=GraspPolicy, base_name="policies.grasping.GraspPolicy",
    implement="implement __call__(views, max_grasps, seed)", error=GraspPolicyNotFoundError, forbidden=":+",
    missing_file_hint=" (train and export one: activegrasp train ebm ..., activegrasp train export --run RUN --out "
                      "{file}; see docs/ebm.md)",
    builtin={
        "antipodal": Entry("policies.grasping.antipodal:AntipodalGraspPolicy"),
        "ebm": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm.pt"}, MODELS_DIR / "ebm.pt"),
        "ebm-uncalibrated": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_uncalibrated.pt"},
                                  MODELS_DIR / "ebm_uncalibrated.pt"),
        # the same weights and energy as ebm.pt; T_cal fitted on executed grasps of YCB scenes (MODEL_CARD.md)
        "ebm-ycbcal": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_ycbcal.pt"}, MODELS_DIR / "ebm_ycbcal.pt"),
        # ebm.pt's samples moved to the middle of what the fingers close on (docs/ebm.md, "Centring the sampled grasps")
        "ebm-centred": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm.pt", "centring": True}, MODELS_DIR / "ebm.pt"),
        # ebm-centred, then grasps outside the friction cone on the observed surface ranked last (docs/ebm.md)
        "ebm-cone": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm.pt", "centring": True, "contact_check": True},
                          MODELS_DIR / "ebm.pt"),
        # v2: ebm.pt's weights trained on with on-policy mined grasps (MODEL_CARD.md, "ebm_v2.pt")
        "ebm-v2": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2.pt"}, MODELS_DIR / "ebm_v2.pt"),
        "ebm-v2-centred": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2.pt", "centring": True},
                                MODELS_DIR / "ebm_v2.pt"),
        # v2 round 2: ebm_v2.pt trained on with ebm-v2-centred's own mined grasps, Platt-calibrated (MODEL_CARD.md)
        "ebm-v2r2": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2r2.pt"}, MODELS_DIR / "ebm_v2r2.pt"),
        "ebm-v2r2-centred": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2r2.pt", "centring": True},
                                  MODELS_DIR / "ebm_v2r2.pt"),
        # ebm_v2.pt's weights and energy, p_S mapped (after ranking) by a Platt calibrator fitted on ebm-v2-centred's
        # executed grasps in training-object clutter (MODEL_CARD.md, "ebm_v2cal.pt")
        "ebm-v2cal": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2cal.pt"}, MODELS_DIR / "ebm_v2cal.pt"),
        "ebm-v2cal-centred": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2cal.pt", "centring": True},
                                   MODELS_DIR / "ebm_v2cal.pt"),
        # ebm-v2-centred ranked by p_S under small pose errors (docs/ebm.md, "Ranking by p_S under pose errors")
        "ebm-v2-robust": Entry(_EBM, {"checkpoint": MODELS_DIR / "ebm_v2.pt", "centring": True, "robust": True},
                               MODELS_DIR / "ebm_v2.pt"),
    })
"""The grasp policies by name (:class:`policies.registry.Registry`)."""


def available_grasp_policies(ready_only: bool = False) -> list[str]:
    """The registered names, sorted. With ``ready_only`` only those whose module can be found and whose
    checkpoint file exists (nothing is imported to check)."""
    return GRASP_POLICIES.names(ready_only)


def register_grasp_policy(name: str, cls: type[GraspPolicy] | str, overwrite: bool = False, **defaults: Any) -> None:
    """Make ``cls`` (a GraspPolicy subclass, or its import path ``"module:Class"``, resolved lazily) available as
    ``make_grasp_policy(name)``; ``defaults`` are constructor keyword arguments. A taken name needs ``overwrite``."""
    GRASP_POLICIES.register(name, cls, overwrite, **defaults)


def unregister_grasp_policy(name: str) -> None:
    """Remove a registered name; a built-in name is restored to its built-in entry."""
    GRASP_POLICIES.unregister(name)


def required_file(name_or_path: str) -> Path | None:
    """The checkpoint a registered name needs (None for import paths and file-free policies)."""
    return GRASP_POLICIES.required_file(name_or_path)


def check_grasp_policy_name(name_or_path: str) -> None:
    """Raise what :func:`make_grasp_policy` would for a bad name or a missing checkpoint, without importing a
    built-in's module (import paths are imported, so a typo in a user class shows up at once)."""
    GRASP_POLICIES.check(name_or_path)


def grasp_policy_class(name_or_path: str) -> type[GraspPolicy]:
    """The class behind a registered name or an import path ``"package.module:ClassName"``."""
    return GRASP_POLICIES.class_of(name_or_path)


def make_grasp_policy(name_or_path: str | GraspPolicy, **kwargs: Any) -> GraspPolicy:
    """A new grasp policy: ``make_grasp_policy("ebm")``, ``make_grasp_policy("my_pkg.mod:MyPolicy", k=3)``.

    ``kwargs`` go to the constructor (over a built-in's defaults, e.g. ``checkpoint=``). An already built
    ``GraspPolicy`` is returned as it is (no kwargs allowed then).
    """
    return GRASP_POLICIES.make(name_or_path, **kwargs)
