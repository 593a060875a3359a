"""Name → factory registries: one per kind of pluggable part (planner, crowd model, risk
evaluator, predictor, benchmark method).

A registry is what the CLI's choices and help text, the benchmark and the demo read, and what
validation names when a name is unknown; adding a part is one new file plus one `register` line.

    from xrdt.registry import Registry
    CROWDS: Registry[type[Crowd]] = Registry("human model")
    CROWDS.register("social_force", SocialForceCrowd, "social force + time-to-collision")
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class Entry(Generic[T]):
    name: str
    value: T
    help: str = ""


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

    def unregister(self, name: str) -> None:
        """Remove `name` (KeyError when it is not registered)."""
        del self._entries[name]

    def get(self, name: str) -> T:
        """The value of `name`; ValueError naming the choices when it is unknown."""
        if name not in self._entries:
            raise ValueError(f"unknown {self.kind} {name!r}; choose from {self.choices()}")
        return self._entries[name].value

    def check(self, name: str) -> str:
        """`name` when registered (ValueError otherwise)."""
        self.get(name)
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
