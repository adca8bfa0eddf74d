"""Did-you-mean hints for names a user typed: the one home of the project's suggestions (simulator-free).

    raise ValueError(f"unknown protocol {name!r}{did_you_mean(name, names)}; shipped protocols: {names}")
    # -> unknown protocol 'paper40' (did you mean 'paper400'?); shipped protocols: [...]
"""
from __future__ import annotations

import difflib
from typing import Iterable

__all__ = ["close_matches", "did_you_mean", "unknown_keys"]


def close_matches(word: str, choices: Iterable[str], n: int = 1, cutoff: float = 0.6,
                  fold_case: bool = False) -> list[str]:
    """Up to ``n`` of ``choices`` that look like ``word`` (difflib's ratio >= ``cutoff``), best first;
    ``fold_case`` compares ``word`` lower-cased."""
    return difflib.get_close_matches(str(word).lower() if fold_case else str(word), [str(c) for c in choices],
                                     n=n, cutoff=cutoff)


def did_you_mean(word: str, choices: Iterable[str], n: int = 1, cutoff: float = 0.6, fold_case: bool = False) -> str:
    """``" (did you mean 'x'?)"`` (or ``'x' or 'y'``) for the closest choices, or ``""`` when none is close."""
    close = close_matches(word, choices, n, cutoff, fold_case)
    return f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""


def unknown_keys(keys: Iterable[str], allowed: Iterable[str]) -> str:
    """``"'k' (did you mean 'key'?), 'j'"``: the keys not in ``allowed``, each with its hint ("" if none)."""
    allowed = list(allowed)
    return ", ".join(f"{k!r}{did_you_mean(k, allowed)}" for k in keys if k not in allowed)
