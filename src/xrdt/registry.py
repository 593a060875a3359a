"""Name → factory registries: one per kind of pluggable part (planner, crowd model, risk
evaluator, predictor, benchmark method).

A registry is what the CLI's choices and help text, the benchmark and the demo read, and what
validation names when a name is unknown; adding a part is one new file plus one `register` line.

    from xrdt.registry import Registry
    CROWDS: Registry[type[Crowd]] = Registry("human model")
    CROWDS.register("social_force", SocialForceCrowd, "social force + time-to-collision")

The registries the command line lists live in `xrdt/catalog.py` with *lazy* entries
(`register_lazy("name", "module:attribute", help)`): their names and help are known without
importing the module, which is imported when the entry is first used, so `xrdt --help` does not
load torch.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Generic, TypeVar, cast

T = TypeVar("T")


@dataclass(frozen=True)
class Entry(Generic[T]):
    name: str
    value: T
    help: str = ""


@dataclass(frozen=True)
class _Lazy:
    """Where a lazy entry's value lives: `module:attribute`."""

    target: str

    def load(self) -> Any:
        module, _, attr = self.target.partition(":")
        return getattr(importlib.import_module(module), attr)


class Registry(Generic[T]):
    """Ordered name → value table for one `kind` (used in error messages)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, Entry[T]] = {}

    def register(self, name: str, value: T, help: str = "") -> T:
        """Add `value` under `name` (a second registration of a name is an error)."""
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self._entries[name] = Entry(name, value, help)
        return value

    def register_lazy(self, name: str, target: str, help: str = "") -> None:
        """Add `name` whose value is `target`, "package.module:attribute", imported when the
        entry is first used (`get`); its name and help are known before."""
        module, sep, attr = target.partition(":")
        if not sep or not module or not attr.isidentifier():
            raise ValueError(f"a lazy {self.kind} target is 'module:attribute', got {target!r}")
        self.register(name, cast(T, _Lazy(target)), help)

    def unregister(self, name: str) -> None:
        """Remove `name` (KeyError when it is not registered)."""
        del self._entries[name]

    def get(self, name: str) -> T:
        """The value of `name`; ValueError naming the choices when it is unknown."""
        if name not in self._entries:
            raise ValueError(f"unknown {self.kind} {name!r}; choose from {self.choices()}")
        entry = self._entries[name]
        if isinstance(entry.value, _Lazy):
            entry = Entry(name, entry.value.load(), entry.help)
            self._entries[name] = entry
        return entry.value

    def check(self, name: str) -> str:
        """`name` when registered (ValueError naming the choices otherwise); imports nothing."""
        if name not in self._entries:
            raise ValueError(f"unknown {self.kind} {name!r}; choose from {self.choices()}")
        return name

    def names(self) -> list[str]:
        return list(self._entries)

    def choices(self, sep: str = ", ") -> str:
        return sep.join(self._entries)

    def describe(self) -> str:
        """'name (help); name (help)' for CLI help text."""
        return "; ".join(
            f"{e.name} ({e.help})" if e.help else e.name for e in self._entries.values()
        )

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)
