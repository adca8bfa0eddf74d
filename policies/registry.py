"""The one registry behind :mod:`policies.views.registry` and :mod:`policies.grasping.registry`.

A :class:`Registry` maps names to classes of one base (or to their import paths ``"module:Class"``, imported on
first use, so listing names imports nothing heavy), with default constructor arguments and a file an entry needs
(a checkpoint). Besides registered names it takes any import path ``"package.module:ClassName"``. Unknown names
and broken paths raise the registry's error (a ``ValueError``) with a did-you-mean hint and the allowed names.
"""
from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

from activegrasp_env.naming import did_you_mean

T = TypeVar("T")

PATH_FORM = "'package.module:ClassName'"


@dataclass(frozen=True)
class Entry:
    """A registered class (or its import path ``module:Class``), its default kwargs and a file it needs."""

    cls: type | str
    kwargs: dict = field(default_factory=dict)
    needs_file: Path | None = None
    """Checked before construction: a missing file is a FileNotFoundError naming it."""


class Registry(Generic[T]):
    """Names -> classes of ``base``.

    ``kind`` names the thing in messages ("view selector"); ``short`` is the word before "name" and in
    construction errors ("selector"); ``base_name`` how users import the base ("policies.views.ViewSelector");
    ``implement`` what a subclass must implement; ``error`` the ValueError subclass raised for unknown names and
    paths; ``forbidden`` characters a name may not hold; ``missing_file_hint`` ends the message of a missing
    needed file.
    """

    def __init__(self, kind: str, short: str, base: type, base_name: str, implement: str,
                 error: type[ValueError], builtin: dict[str, Entry], forbidden: str = ":",
                 missing_file_hint: str = ""):
        self.kind, self.short, self.base, self.base_name, self.implement = kind, short, base, base_name, implement
        self.error, self.forbidden, self.missing_file_hint = error, forbidden, missing_file_hint
        self.builtin = dict(builtin)
        self.entries: dict[str, Entry] = dict(builtin)

    # ------------------------------------------------------------------------------------------------ listing
    def names(self, ready_only: bool = False) -> list[str]:
        """The registered names, sorted. With ``ready_only`` only those whose module can be found and whose
        needed file exists (nothing is imported to check)."""
        names = sorted(self.entries)
        return [n for n in names if self._ready(self.entries[n])] if ready_only else names

    def required_file(self, name: str) -> Path | None:
        entry = self.entries.get(str(name).strip())
        return entry.needs_file if entry is not None else None

    # ------------------------------------------------------------------------------------------- registering
    def register(self, name: str, cls: type | str, overwrite: bool = False, **defaults: Any) -> None:
        if (not isinstance(name, str) or not name or name != name.strip()
                or any(c in name for c in self.forbidden)):
            chars = " or ".join(repr(c) for c in self.forbidden) if len(self.forbidden) <= 1 else \
                ", ".join(repr(c) for c in self.forbidden)
            raise ValueError(f"{self.short} name must be a non-empty string without {chars} or surrounding spaces, "
                             f"got {name!r}")
        if name in self.entries and not overwrite:
            raise ValueError(f"{self.short} name {name!r} is already registered ({_describe(self.entries[name].cls)}); "
                             "pass overwrite=True to replace it")
        if isinstance(cls, str):
            self._split_path(cls)  # syntax check now; the import happens on first use
        else:
            self._check_class(cls, repr(name))
        self.entries[name] = Entry(cls, dict(defaults))

    def unregister(self, name: str) -> None:
        """Remove a registered name; a built-in name is restored to its built-in entry."""
        if name not in self.entries:
            raise self.unknown(name)
        if name in self.builtin:
            self.entries[name] = self.builtin[name]
        else:
            del self.entries[name]

    # ------------------------------------------------------------------------------------------------ lookup
    def key(self, name_or_path: Any) -> str:
        if not isinstance(name_or_path, str):
            raise TypeError(f"{self.kind} must be given by name or import path (a str), got "
                            f"{type(name_or_path).__name__}")
        return name_or_path.strip()

    def check(self, name_or_path: str) -> None:
        """Raise what :meth:`make` would for a bad name or a missing file, without importing a built-in's
        module (import paths are imported, so a typo in a user class shows at once)."""
        key = self.key(name_or_path)
        if key in self.entries:
            self.check_file(key)
        elif ":" in key:
            self.import_class(key, what=f"{self.short} import path {key!r}")
        else:
            raise self.unknown(key)

    def class_of(self, name_or_path: str) -> type:
        """The class behind a registered name or an import path ``"package.module:ClassName"``."""
        key = self.key(name_or_path)
        if key in self.entries:
            entry = self.entries[key]
            if isinstance(entry.cls, str):
                entry = Entry(self.import_class(entry.cls, what=f"{self.short} {key!r}"), entry.kwargs, entry.needs_file)
                self.entries[key] = entry
            return entry.cls  # type: ignore[return-value]
        if ":" in key:
            return self.import_class(key, what=f"{self.short} import path {key!r}")
        raise self.unknown(key)

    def make(self, name_or_path: str | T, **kwargs: Any) -> T:
        """A new instance: ``kwargs`` go to the constructor, over a built-in's defaults. An already built
        instance is returned as it is (no kwargs allowed then)."""
        if isinstance(name_or_path, self.base):
            if kwargs:
                raise TypeError(f"keyword arguments given with an already constructed {self.kind}")
            return name_or_path  # type: ignore[return-value]
        key = self.key(name_or_path)
        entry = self.entries.get(key)
        if entry is not None and "checkpoint" not in kwargs:
            self.check_file(key)
        cls = self.class_of(key)
        return self.construct(cls, key, {**(entry.kwargs if entry is not None else {}), **kwargs})

    def construct(self, cls: type, key: str, args: dict) -> T:
        try:
            return cls(**args)
        except TypeError as e:
            raise TypeError(f"could not construct {self.short} {key!r} ({cls.__module__}.{cls.__qualname__}) "
                            f"with {sorted(args)}: {e}") from e

    # --------------------------------------------------------------------------------------------- checking
    def unknown(self, name: str) -> ValueError:
        names = sorted(self.entries)
        hint = did_you_mean(name, names, n=2, cutoff=0.5, fold_case=True)
        return self.error(f"unknown {self.kind} {name!r}{hint}; allowed names: {names}, or a class by import path "
                          f"{PATH_FORM}")

    def check_file(self, name: str) -> None:
        entry = self.entries[name]
        if entry.needs_file is not None and not Path(entry.needs_file).is_file():
            raise FileNotFoundError(f"{self.kind} {name!r} needs the checkpoint {entry.needs_file}, which does not "
                                    f"exist{self.missing_file_hint.format(file=entry.needs_file)}")

    def _ready(self, entry: Entry) -> bool:
        if entry.needs_file is not None and not Path(entry.needs_file).is_file():
            return False
        if not isinstance(entry.cls, str):
            return True
        try:
            return importlib.util.find_spec(self._split_path(entry.cls)[0]) is not None
        except (ImportError, ValueError):  # a missing parent package
            return False

    def _split_path(self, path: str) -> tuple[str, str]:
        mod, sep, attr = path.partition(":")
        if not sep or not mod.strip() or not attr.strip() or ":" in attr:
            raise self.error(f"import path must look like {PATH_FORM}, got {path!r}")
        return mod.strip(), attr.strip()

    def import_class(self, path: str, what: str) -> type:
        mod_name, attr = self._split_path(path)
        try:
            mod = importlib.import_module(mod_name)
        except ModuleNotFoundError as e:
            if e.name is not None and mod_name.startswith(e.name):
                raise self.error(f"{what}: module {mod_name!r} not found ({path!r})") from e
            raise  # the module exists but one of its own imports is missing: show the real error
        obj: Any = mod
        for part in attr.split("."):
            if not hasattr(obj, part):
                public = sorted(n for n, v in vars(mod).items() if isinstance(v, type) and issubclass(v, self.base))
                raise self.error(f"{what}: module {mod_name!r} has no attribute {attr!r}{did_you_mean(part, public)}"
                                 + (f"; its {self.base.__name__} classes: {public}" if public else ""))
            obj = getattr(obj, part)
        return self._check_class(obj, what)

    def _check_class(self, obj: Any, what: str) -> type:
        if not isinstance(obj, type):
            raise TypeError(f"{what} is {obj!r}, not a class (expected a subclass of {self.base_name})")
        if not issubclass(obj, self.base):
            raise TypeError(f"{what} is {obj.__module__}.{obj.__qualname__}, which does not subclass "
                            f"{self.base_name} ({self.implement})")
        return obj


def _describe(entry: type | str) -> str:
    return entry if isinstance(entry, str) else f"{entry.__module__}:{entry.__qualname__}"
