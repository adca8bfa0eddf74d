"""Benchmark methods: ``"<view selector>+<grasp policy>"`` strings, e.g. ``random+antipodal`` or ``fisherrf+ebm``.

The selector part is a name of :mod:`policies.views.registry` (``random``, ``top``, ``fisherrf``,
``breyer``, ``activegrasp``), a trained RL agent ``rl:<run dir>`` (``activegrasp train rl``), an alias below, or a class
by import path ``package.module:Class``; the grasp part is a
name of :mod:`policies.grasping.registry` (``antipodal``, ``ebm``, ``ebm-uncalibrated``, ``ebm-ycbcal``, ``ebm-centred``) or an
import path.

=================  =========================================================================================
alias              meaning
=================  =========================================================================================
``random10``       the random selector with 8 more views than the protocol (the paper's Random-10: a view
                   budget of 10 on the 2-view protocols)
=================  =========================================================================================

``table:KxR`` in the selector's place is not a selector: it makes the runner build the view-outcome table
(:mod:`benchmarks.view_table`, ``activegrasp bench table``), K candidates and R grasp seeds per trial.

A method given without a grasp policy (``activegrasp``) uses the benchmark's default grasp policy,
:data:`DEFAULT_GRASP_POLICY` (``ebm-v2-centred``), and is recorded by its full name (``activegrasp+ebm-v2-centred``).
A grasp policy's name never changes what it runs: the default moved from ``ebm-centred`` (grasp model v1) to
``ebm-v2-centred`` in 0.3, and records of ``...+ebm-centred`` still run v1. A selector that scores with a grasp
model (ActiveGrasp) uses the grasp policy's (:meth:`~policies.views.base.ViewSelector.use_grasp_policy`):
``activegrasp+ebm-v2-centred`` computes its gain with v2; ``activegrasp-v1model`` keeps v1's whatever the policy.

The paper's methods, with that grasp policy: ``random``, ``random10``, ``fisherrf``, ``breyer``, ``activegrasp``
and ``activegrasp-eq9`` (the printed Eq. 9) (:data:`PAPER_METHODS`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from activegrasp_env.naming import did_you_mean

SELECTOR_ALIASES: dict[str, tuple[str, int]] = {"random10": ("random", 8)}
"""alias -> (selector name, views added to the protocol's view budget)."""
DEFAULT_GRASP_POLICY = "ebm-v2-centred"
"""The grasp policy of a method given as a selector alone: grasp model v2 with centring (docs/ebm.md; it beats v1's
``ebm-centred`` on all 400 ``paper400`` trials, experiments/ebm_v2/results.md). ``ebm-centred`` until 0.3."""
PAPER_METHODS = tuple(f"{s}+{DEFAULT_GRASP_POLICY}" for s in ("random", "random10", "fisherrf", "breyer", "activegrasp",
                                                              "activegrasp-eq9"))


class MethodError(ValueError):
    """A method string that does not name a selector and a grasp policy."""


@dataclass(frozen=True)
class Method:
    """A parsed method: what the runner builds in every worker."""

    name: str
    """The method string as written (the ``method`` of a record)."""
    selector: str
    """Selector name or import path (aliases resolved)."""
    grasp: str
    """Grasp policy name or import path."""
    extra_views: int = 0
    """Views added to the protocol's view budget."""

    def view_budget(self, protocol_budget: int) -> int:
        return protocol_budget + self.extra_views

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def selector_names() -> list[str]:
    from policies.views.registry import available_selectors

    return sorted({*available_selectors(), *SELECTOR_ALIASES})


def grasp_names() -> list[str]:
    from policies.grasping.registry import available_grasp_policies

    return available_grasp_policies()


def parse_method(spec: str, check_files: bool = True) -> Method:
    """``"fisherrf+ebm"`` -> Method; MethodError with a "did you mean" for unknown parts. Import paths are
    imported (so a typo shows now, not in a worker); with ``check_files`` a grasp policy's missing
    checkpoint is a FileNotFoundError naming the file."""
    from policies.grasping.registry import GraspPolicyNotFoundError, check_grasp_policy_name
    from policies.views.registry import SelectorNotFoundError, selector_class

    if not isinstance(spec, str) or spec.count("+") > 1 or not spec.strip():
        raise MethodError(f"a method is '<view selector>+<grasp policy>' (at most one '+'; without one the grasp "
                          f"policy is {DEFAULT_GRASP_POLICY!r}), got {spec!r}; e.g. {list(PAPER_METHODS)}")
    if "+" not in spec:
        spec = f"{spec.strip()}+{DEFAULT_GRASP_POLICY}"
    sel, grasp = (part.strip() for part in spec.split("+"))
    if not sel or not grasp:
        raise MethodError(f"method {spec!r}: both the view selector and the grasp policy must be given")
    extra = 0
    if sel.startswith("table:"):  # the view-outcome table (benchmarks.view_table), run by the runner like a method
        from .view_table import parse_table_selector

        try:
            parse_table_selector(sel)
        except ValueError as e:
            raise MethodError(f"method {spec!r}: {e}") from None
    elif sel in SELECTOR_ALIASES:
        sel, extra = SELECTOR_ALIASES[sel]
    elif ":" in sel:
        try:
            selector_class(sel)
        except (SelectorNotFoundError, TypeError) as e:
            raise MethodError(f"method {spec!r}: {e}") from None
        except FileNotFoundError as e:  # rl:<run dir> without an agent
            raise FileNotFoundError(f"method {spec!r}: {e}") from None
    elif sel not in selector_names():
        raise MethodError(f"method {spec!r}: unknown view selector {sel!r}{_hint(sel, selector_names())}; allowed: "
                          f"{selector_names()}, or a class by import path 'package.module:Class'")
    if ":" not in grasp and grasp not in grasp_names():
        raise MethodError(f"method {spec!r}: unknown grasp policy {grasp!r}{_hint(grasp, grasp_names())}; allowed: "
                          f"{grasp_names()}, or a class by import path 'package.module:Class'")
    if ":" in grasp or check_files:
        try:
            check_grasp_policy_name(grasp)
        except (GraspPolicyNotFoundError, TypeError) as e:
            raise MethodError(f"method {spec!r}: {e}") from None
        except FileNotFoundError as e:
            raise FileNotFoundError(f"method {spec!r}: {e}") from None
    return Method(name=f"{spec.split('+')[0].strip()}+{grasp}", selector=sel, grasp=grasp, extra_views=extra)


def parse_methods(specs: list[str], check_files: bool = True) -> list[Method]:
    """Several methods; a repeated one is an error."""
    methods = [parse_method(s, check_files) for s in specs]
    names = [m.name for m in methods]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise MethodError(f"method(s) {dup} given more than once")
    if not methods:
        raise MethodError(f"no method given; e.g. {list(PAPER_METHODS)}")
    return methods


def build(method: Method):
    """(view selector, grasp policy) instances of a method (called once per worker)."""
    from policies.grasping.registry import make_grasp_policy
    from policies.views.registry import make_selector

    if method.selector.startswith("table:"):
        return None, make_grasp_policy(method.grasp)  # a view table chooses no view: it takes them all
    selector, policy = make_selector(method.selector), make_grasp_policy(method.grasp)
    selector.use_grasp_policy(policy)  # ActiveGrasp scores with the model that grasps (its own file if pinned)
    return selector, policy


def _hint(word: str, choices: list[str]) -> str:
    return did_you_mean(word, choices, n=2, cutoff=0.5, fold_case=True)
