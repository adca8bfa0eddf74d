"""View selectors by name: ``make_selector("fisherrf")``, or a user class by import path ``"pkg.mod:Class"``.

Built-in names (each resolved lazily, so importing this module imports neither torch nor the Gaussian map):

====================  ==================================================  ==========================================
name                  class                                               module
====================  ==================================================  ==========================================
``random``            :class:`~policies.views.random.RandomViewSelector`  ``policies.views.random``
``fisherrf``          :class:`~policies.views.fisherrf.FisherRFSelector`  ``policies.views.fisherrf``
``breyer``            :class:`~policies.views.breyer.BreyerSelector`      ``policies.views.breyer``
``activegrasp``       ``ActiveGraspSelector``                             ``policies.views.activegrasp``
``activegrasp-means`` ``ActiveGraspMeansSelector`` (lambda on the means)  ``policies.views.activegrasp``
``rl:<run dir>``      :class:`~policies.views.rl.RLViewSelector`          ``policies.views.rl`` (a trained agent)
====================  ==================================================  ==========================================

A researcher adds a selector in one file and either registers it (``register_selector("mine", MySelector)``)
or passes its import path (``make_selector("my_pkg.my_mod:MySelector", some_option=3)``); the benchmark, the
demo and the RL wrapper then pick it up by that string. Every class must subclass
:class:`~policies.views.base.ViewSelector`. Unknown names raise a ``ValueError`` with a "did you mean"
suggestion and the allowed names.
"""
from __future__ import annotations

import difflib
import importlib
import importlib.util
from typing import Any

from .base import ViewSelector

_BUILTIN: dict[str, str] = {
    "random": "policies.views.random:RandomViewSelector",
    "fisherrf": "policies.views.fisherrf:FisherRFSelector",
    "breyer": "policies.views.breyer:BreyerSelector",
    "activegrasp": "policies.views.activegrasp:ActiveGraspSelector",
    "activegrasp-means": "policies.views.activegrasp:ActiveGraspMeansSelector",
}
_REGISTRY: dict[str, type[ViewSelector] | str] = dict(_BUILTIN)
RL_PREFIX = "rl:"
"""``rl:<run dir>`` names a trained RL agent (:class:`policies.views.rl.RLViewSelector`), not an import path."""
"""name -> the class, or its import path ``module:Class`` (resolved on first use)."""


class SelectorNotFoundError(ValueError):
    """An unknown selector name, or an import path that does not lead to a class."""


def available_selectors(importable_only: bool = False) -> list[str]:
    """The registered names, sorted. With ``importable_only`` only those whose module can be found (e.g.
    ``activegrasp`` is registered before its module exists); nothing is imported to check."""
    names = sorted(_REGISTRY)
    if importable_only:
        names = [n for n in names if _module_exists(_REGISTRY[n])]
    return names


def register_selector(name: str, cls: type[ViewSelector] | str, overwrite: bool = False) -> None:
    """Make ``cls`` (a ViewSelector subclass, or its import path ``"module:Class"``, resolved lazily) available as
    ``make_selector(name)``. Re-registering a taken name needs ``overwrite=True``."""
    if not isinstance(name, str) or not name or ":" in name or name != name.strip():
        raise ValueError(f"selector name must be a non-empty string without ':' or surrounding spaces, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"selector name {name!r} is already registered ({_describe(_REGISTRY[name])}); "
                         "pass overwrite=True to replace it")
    if isinstance(cls, str):
        _split_path(cls)  # syntax check now; the import happens on first use
    else:
        _check_class(cls, repr(name))
    _REGISTRY[name] = cls


def unregister_selector(name: str) -> None:
    """Remove a registered name; a built-in name is restored to its built-in class."""
    if name not in _REGISTRY:
        raise _unknown(name)
    if name in _BUILTIN:
        _REGISTRY[name] = _BUILTIN[name]
    else:
        del _REGISTRY[name]


def selector_class(name_or_path: str) -> type[ViewSelector]:
    """The class behind a registered name or an import path ``"package.module:ClassName"``."""
    if not isinstance(name_or_path, str):
        raise TypeError(f"selector must be given by name or import path (a str), got {type(name_or_path).__name__}")
    key = name_or_path.strip()
    if key.startswith(RL_PREFIX):
        from .rl import RLViewSelector, agent_paths

        agent_paths(key[len(RL_PREFIX):])  # a missing agent is a FileNotFoundError naming the file, now
        return RLViewSelector
    if key in _REGISTRY:
        entry = _REGISTRY[key]
        if isinstance(entry, str):
            entry = _import_class(entry, what=f"selector {key!r}")
            _REGISTRY[key] = entry
        return entry
    if ":" in key:
        return _import_class(key, what=f"selector import path {key!r}")
    raise _unknown(key)


def make_selector(name_or_path: str | ViewSelector, **kwargs: Any) -> ViewSelector:
    """A new selector: ``make_selector("breyer", downsample=4)``, ``make_selector("my_pkg.mod:MySelector")``.

    ``kwargs`` go to the class's constructor. An already built ``ViewSelector`` is returned as it is (no
    kwargs allowed then), so callers can accept either.
    """
    if isinstance(name_or_path, ViewSelector):
        if kwargs:
            raise TypeError("keyword arguments given with an already constructed selector")
        return name_or_path
    cls = selector_class(name_or_path)
    if name_or_path.strip().startswith(RL_PREFIX):
        kwargs = {"path": name_or_path.strip()[len(RL_PREFIX):], **kwargs}
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise TypeError(f"could not construct selector {name_or_path!r} ({cls.__module__}.{cls.__qualname__}) "
                        f"with {sorted(kwargs)}: {e}") from e


# --------------------------------------------------------------------------------------------------- helpers
def _unknown(name: str) -> SelectorNotFoundError:
    names = sorted(_REGISTRY)
    close = difflib.get_close_matches(name.lower(), names, n=2, cutoff=0.5)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    return SelectorNotFoundError(
        f"unknown view selector {name!r}{hint}; allowed names: {names}, or a class by import path "
        "'package.module:ClassName'"
    )


def _split_path(path: str) -> tuple[str, str]:
    mod, sep, attr = path.partition(":")
    if not sep or not mod or not attr or ":" in attr:
        raise SelectorNotFoundError(f"import path must look like 'package.module:ClassName', got {path!r}")
    return mod.strip(), attr.strip()


def _module_exists(entry: type | str) -> bool:
    if not isinstance(entry, str):
        return True
    mod = _split_path(entry)[0]
    try:
        return importlib.util.find_spec(mod) is not None
    except (ImportError, ValueError):  # a missing parent package
        return False


def _import_class(path: str, what: str) -> type[ViewSelector]:
    mod_name, attr = _split_path(path)
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        if e.name is not None and mod_name.startswith(e.name):
            raise SelectorNotFoundError(f"{what}: module {mod_name!r} not found ({path!r})") from e
        raise  # the module exists but one of its own imports is missing: show the real error
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            public = sorted(n for n, v in vars(mod).items() if isinstance(v, type) and issubclass(v, ViewSelector))
            raise SelectorNotFoundError(f"{what}: module {mod_name!r} has no attribute {attr!r}"
                                        + (f"; its ViewSelector classes: {public}" if public else ""))
        obj = getattr(obj, part)
    return _check_class(obj, what)


def _check_class(obj: Any, what: str) -> type[ViewSelector]:
    if not isinstance(obj, type):
        raise TypeError(f"{what} is {obj!r}, not a class (expected a subclass of policies.views.ViewSelector)")
    if not issubclass(obj, ViewSelector):
        raise TypeError(f"{what} is {obj.__module__}.{obj.__qualname__}, which does not subclass "
                        "policies.views.ViewSelector (implement score(observation) on a ViewSelector subclass)")
    return obj


def _describe(entry: type | str) -> str:
    return entry if isinstance(entry, str) else f"{entry.__module__}:{entry.__qualname__}"
