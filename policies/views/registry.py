"""View selectors by name: ``make_selector("fisherrf")``, or a user class by import path ``"pkg.mod:Class"``.

Built-in names (each resolved lazily, so importing this module imports neither torch nor the Gaussian map):

=========================  ==================================================  ==========================================
name                       class                                               module
=========================  ==================================================  ==========================================
``random``                 :class:`~policies.views.random.RandomViewSelector`  ``policies.views.random``
``fisherrf``               :class:`~policies.views.fisherrf.FisherRFSelector`  ``policies.views.fisherrf``
``breyer``                 :class:`~policies.views.breyer.BreyerSelector`      ``policies.views.breyer``
``top``                    :class:`~policies.views.top.TopViewSelector` (the   ``policies.views.top``
                           view most from above; a scene-blind baseline)
``activegrasp``            ``ActiveGraspSelector`` (the authors' run form,     ``policies.views.activegrasp``
                           unbiased grad_eta^2)
``activegrasp-eq9``        ``ActiveGraspEq9Selector`` (the printed Eq. 9)      ``policies.views.activegrasp``
``activegrasp-means``      ``ActiveGraspMeansSelector`` (Eq. 9, lambda on      ``policies.views.activegrasp``
                           the means)
``activegrasp-v1model``    ``ActiveGraspV1ModelSelector`` (``activegrasp``     ``policies.views.activegrasp``
                           scored by grasp model v1 whatever the grasp
                           policy; ``activegrasp-eq9-v1model`` likewise)
``rl:<run dir>``           :class:`~policies.views.rl.RLViewSelector`          ``policies.views.rl`` (a trained agent;
                                                                               ``rl:rl_main``: the shipped one)
=========================  ==================================================  ==========================================

A researcher adds a selector in one file and either registers it (``register_selector("mine", MySelector)``)
or passes its import path (``make_selector("my_pkg.my_mod:MySelector", some_option=3)``); the benchmark, the
demo and the RL wrapper then pick it up by that string. Every class must subclass
:class:`~policies.views.base.ViewSelector`. Unknown names raise a ``ValueError`` with a "did you mean"
suggestion and the allowed names.
"""
from __future__ import annotations

from typing import Any

from ..registry import Entry, Registry
from .base import ViewSelector

RL_PREFIX = "rl:"
"""``rl:<run dir>`` names a trained RL agent (:class:`policies.views.rl.RLViewSelector`), not an import path."""


class SelectorNotFoundError(ValueError):
    """An unknown selector name, or an import path that does not lead to a class."""


SELECTORS: Registry[ViewSelector] = Registry(
    kind="view selector", short="selector", base=ViewSelector, base_name="policies.views.ViewSelector",
    implement="implement score(observation) on a ViewSelector subclass", error=SelectorNotFoundError,
    builtin={
        "random": Entry("policies.views.random:RandomViewSelector"),
        "fisherrf": Entry("policies.views.fisherrf:FisherRFSelector"),
        "breyer": Entry("policies.views.breyer:BreyerSelector"),
        "top": Entry("policies.views.top:TopViewSelector"),
        "activegrasp": Entry("policies.views.activegrasp:ActiveGraspSelector"),
        "activegrasp-means": Entry("policies.views.activegrasp:ActiveGraspMeansSelector"),
        "activegrasp-eq9": Entry("policies.views.activegrasp:ActiveGraspEq9Selector"),
        "activegrasp-v1model": Entry("policies.views.activegrasp:ActiveGraspV1ModelSelector"),
        "activegrasp-eq9-v1model": Entry("policies.views.activegrasp:ActiveGraspEq9V1ModelSelector"),
    })
"""The view selectors by name (:class:`policies.registry.Registry`)."""


def available_selectors(importable_only: bool = False) -> list[str]:
    """The registered names, sorted. With ``importable_only`` only those whose module can be found (nothing is
    imported to check)."""
    return SELECTORS.names(ready_only=importable_only)


def register_selector(name: str, cls: type[ViewSelector] | str, overwrite: bool = False) -> None:
    """Make ``cls`` (a ViewSelector subclass, or its import path ``"module:Class"``, resolved lazily) available as
    ``make_selector(name)``. Re-registering a taken name needs ``overwrite=True``."""
    SELECTORS.register(name, cls, overwrite)


def unregister_selector(name: str) -> None:
    """Remove a registered name; a built-in name is restored to its built-in class."""
    SELECTORS.unregister(name)


def selector_class(name_or_path: str) -> type[ViewSelector]:
    """The class behind a registered name, ``rl:<run dir>`` or an import path ``"package.module:ClassName"``."""
    key = SELECTORS.key(name_or_path)
    if key.startswith(RL_PREFIX):
        from .rl import RLViewSelector, agent_paths

        agent_paths(key[len(RL_PREFIX):])  # a missing agent is a FileNotFoundError naming the file, now
        return RLViewSelector
    return SELECTORS.class_of(key)


def make_selector(name_or_path: str | ViewSelector, **kwargs: Any) -> ViewSelector:
    """A new selector: ``make_selector("breyer", downsample=4)``, ``make_selector("my_pkg.mod:MySelector")``.

    ``kwargs`` go to the class's constructor. An already built ``ViewSelector`` is returned as it is (no
    kwargs allowed then), so callers can accept either.
    """
    if isinstance(name_or_path, ViewSelector) or not SELECTORS.key(name_or_path).startswith(RL_PREFIX):
        return SELECTORS.make(name_or_path, **kwargs)
    key = SELECTORS.key(name_or_path)
    return SELECTORS.construct(selector_class(key), key, {"path": key[len(RL_PREFIX):], **kwargs})
