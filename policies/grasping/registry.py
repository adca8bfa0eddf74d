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
=====================  =====================================================  ==========================================

A missing checkpoint is a ``FileNotFoundError`` that names the file. Add a policy in one file and either
register it (``register_grasp_policy("mine", MyPolicy)``) or pass its import path
(``make_grasp_policy("my_pkg.my_mod:MyPolicy", some_option=3)``); the benchmark runner then takes it by that
string (method ``random+my_pkg.my_mod:MyPolicy``). Every class must subclass
:class:`~policies.grasping.base.GraspPolicy`. Unknown names raise a ``ValueError`` with a "did you mean"
suggestion and the allowed names (the same rules as :mod:`policies.views.registry`).
"""
from __future__ import annotations

import difflib
import importlib
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from activegrasp_assets import asset_path

from .base import GraspPolicy

MODELS_DIR = asset_path("models")
"""Where the shipped checkpoints live."""


@dataclass(frozen=True)
class _Entry:
    """A registered policy: its class (or import path ``module:Class``), default kwargs, a file it needs."""

    cls: type[GraspPolicy] | str
    kwargs: dict = field(default_factory=dict)
    needs_file: Path | None = None
    """Checked before construction: a missing file is a FileNotFoundError naming it."""


_BUILTIN: dict[str, _Entry] = {
    "antipodal": _Entry("policies.grasping.antipodal:AntipodalGraspPolicy"),
    "ebm": _Entry("policies.grasping.ebm.policy:EBMGraspPolicy", {"checkpoint": MODELS_DIR / "ebm.pt"},
                  MODELS_DIR / "ebm.pt"),
    "ebm-uncalibrated": _Entry("policies.grasping.ebm.policy:EBMGraspPolicy",
                               {"checkpoint": MODELS_DIR / "ebm_uncalibrated.pt"}, MODELS_DIR / "ebm_uncalibrated.pt"),
    # the same weights and energy as ebm.pt; T_cal fitted on executed grasps of YCB scenes (assets/models/MODEL_CARD.md)
    "ebm-ycbcal": _Entry("policies.grasping.ebm.policy:EBMGraspPolicy", {"checkpoint": MODELS_DIR / "ebm_ycbcal.pt"},
                         MODELS_DIR / "ebm_ycbcal.pt"),
    # ebm.pt's samples moved to the middle of what the fingers close on (docs/ebm.md, "Centring the sampled grasps")
    "ebm-centred": _Entry("policies.grasping.ebm.policy:EBMGraspPolicy", {"checkpoint": MODELS_DIR / "ebm.pt", "centring": True},
                          MODELS_DIR / "ebm.pt"),
}
_REGISTRY: dict[str, _Entry] = dict(_BUILTIN)


class GraspPolicyNotFoundError(ValueError):
    """An unknown grasp-policy name, or an import path that does not lead to a class."""


def available_grasp_policies(ready_only: bool = False) -> list[str]:
    """The registered names, sorted. With ``ready_only`` only those whose module can be found and whose
    checkpoint file exists (nothing is imported to check)."""
    names = sorted(_REGISTRY)
    if ready_only:
        names = [n for n in names if _ready(_REGISTRY[n])]
    return names


def register_grasp_policy(name: str, cls: type[GraspPolicy] | str, overwrite: bool = False, **defaults: Any) -> None:
    """Make ``cls`` (a GraspPolicy subclass, or its import path ``"module:Class"``, resolved lazily) available as
    ``make_grasp_policy(name)``; ``defaults`` are constructor keyword arguments. A taken name needs ``overwrite``."""
    if not isinstance(name, str) or not name or ":" in name or "+" in name or name != name.strip():
        raise ValueError(f"grasp policy name must be a non-empty string without ':', '+' or surrounding spaces, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"grasp policy name {name!r} is already registered ({_describe(_REGISTRY[name].cls)}); "
                         "pass overwrite=True to replace it")
    if isinstance(cls, str):
        _split_path(cls)
    else:
        _check_class(cls, repr(name))
    _REGISTRY[name] = _Entry(cls, dict(defaults))


def unregister_grasp_policy(name: str) -> None:
    """Remove a registered name; a built-in name is restored to its built-in entry."""
    if name not in _REGISTRY:
        raise _unknown(name)
    if name in _BUILTIN:
        _REGISTRY[name] = _BUILTIN[name]
    else:
        del _REGISTRY[name]


def required_file(name_or_path: str) -> Path | None:
    """The checkpoint a registered name needs (None for import paths and file-free policies)."""
    entry = _REGISTRY.get(str(name_or_path).strip())
    return entry.needs_file if entry is not None else None


def check_grasp_policy_name(name_or_path: str) -> None:
    """Raise what :func:`make_grasp_policy` would for a bad name or a missing checkpoint, without importing a
    built-in's module (import paths are imported, so a typo in a user class shows up at once)."""
    key = _key(name_or_path)
    if key in _REGISTRY:
        _check_file(key, _REGISTRY[key])
    elif ":" in key:
        _import_class(key, what=f"grasp policy import path {key!r}")
    else:
        raise _unknown(key)


def grasp_policy_class(name_or_path: str) -> type[GraspPolicy]:
    """The class behind a registered name or an import path ``"package.module:ClassName"``."""
    key = _key(name_or_path)
    if key in _REGISTRY:
        entry = _REGISTRY[key]
        if isinstance(entry.cls, str):
            entry = _Entry(_import_class(entry.cls, what=f"grasp policy {key!r}"), entry.kwargs, entry.needs_file)
            _REGISTRY[key] = entry
        return entry.cls  # type: ignore[return-value]
    if ":" in key:
        return _import_class(key, what=f"grasp policy import path {key!r}")
    raise _unknown(key)


def make_grasp_policy(name_or_path: str | GraspPolicy, **kwargs: Any) -> GraspPolicy:
    """A new grasp policy: ``make_grasp_policy("ebm")``, ``make_grasp_policy("my_pkg.mod:MyPolicy", k=3)``.

    ``kwargs`` go to the constructor (over a built-in's defaults, e.g. ``checkpoint=``). An already built
    ``GraspPolicy`` is returned as it is (no kwargs allowed then).
    """
    if isinstance(name_or_path, GraspPolicy):
        if kwargs:
            raise TypeError("keyword arguments given with an already constructed grasp policy")
        return name_or_path
    key = _key(name_or_path)
    entry = _REGISTRY.get(key)
    if entry is not None and "checkpoint" not in kwargs:
        _check_file(key, entry)
    cls = grasp_policy_class(key)
    args = {**(entry.kwargs if entry is not None else {}), **kwargs}
    try:
        return cls(**args)
    except TypeError as e:
        raise TypeError(f"could not construct grasp policy {key!r} ({cls.__module__}.{cls.__qualname__}) "
                        f"with {sorted(args)}: {e}") from e


# --------------------------------------------------------------------------------------------------- helpers
def _key(name_or_path: Any) -> str:
    if not isinstance(name_or_path, str):
        raise TypeError(f"grasp policy must be given by name or import path (a str), got {type(name_or_path).__name__}")
    return name_or_path.strip()


def _check_file(name: str, entry: _Entry) -> None:
    if entry.needs_file is not None and not Path(entry.needs_file).is_file():
        raise FileNotFoundError(
            f"grasp policy {name!r} needs the checkpoint {entry.needs_file}, which does not exist "
            "(train and export one: activegrasp train ebm ..., activegrasp train export --run RUN --out "
            f"{entry.needs_file}; see docs/ebm.md)")


def _ready(entry: _Entry) -> bool:
    if entry.needs_file is not None and not Path(entry.needs_file).is_file():
        return False
    if not isinstance(entry.cls, str):
        return True
    try:
        return importlib.util.find_spec(_split_path(entry.cls)[0]) is not None
    except (ImportError, ValueError):
        return False


def _unknown(name: str) -> GraspPolicyNotFoundError:
    names = sorted(_REGISTRY)
    close = difflib.get_close_matches(name.lower(), names, n=2, cutoff=0.5)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    return GraspPolicyNotFoundError(
        f"unknown grasp policy {name!r}{hint}; allowed names: {names}, or a class by import path "
        "'package.module:ClassName'")


def _split_path(path: str) -> tuple[str, str]:
    mod, sep, attr = path.partition(":")
    if not sep or not mod.strip() or not attr.strip() or ":" in attr:
        raise GraspPolicyNotFoundError(f"import path must look like 'package.module:ClassName', got {path!r}")
    return mod.strip(), attr.strip()


def _import_class(path: str, what: str) -> type[GraspPolicy]:
    mod_name, attr = _split_path(path)
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        if e.name is not None and mod_name.startswith(e.name):
            raise GraspPolicyNotFoundError(f"{what}: module {mod_name!r} not found ({path!r})") from e
        raise  # the module exists but one of its own imports is missing: show the real error
    obj: Any = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            public = sorted(n for n, v in vars(mod).items() if isinstance(v, type) and issubclass(v, GraspPolicy))
            close = difflib.get_close_matches(part, public, n=1)
            raise GraspPolicyNotFoundError(f"{what}: module {mod_name!r} has no attribute {attr!r}"
                                           + (f" (did you mean {close[0]!r}?)" if close else "")
                                           + (f"; its GraspPolicy classes: {public}" if public else ""))
        obj = getattr(obj, part)
    return _check_class(obj, what)


def _check_class(obj: Any, what: str) -> type[GraspPolicy]:
    if not isinstance(obj, type):
        raise TypeError(f"{what} is {obj!r}, not a class (expected a subclass of policies.grasping.GraspPolicy)")
    if not issubclass(obj, GraspPolicy):
        raise TypeError(f"{what} is {obj.__module__}.{obj.__qualname__}, which does not subclass "
                        "policies.grasping.GraspPolicy (implement __call__(views, max_grasps, seed))")
    return obj


def _describe(entry: type | str) -> str:
    return entry if isinstance(entry, str) else f"{entry.__module__}:{entry.__qualname__}"
