"""One registry per ablation axis (data source, heterogeneity encoding, policy, row): a name maps to the one
class or function that implements it, so the allowed choices, the dispatch and the labels come from one place.

A new variant is its class, registered with `@REGISTRY.register("name")`, plus a yaml in its `conf/` group.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

from hybrid.core.validation import check_choice

T = TypeVar("T")


class Registry(Generic[T]):
    """Names of one axis, in registration order, each with its entry."""

    def __init__(self, key: str) -> None:
        self.key = key  # the config key that names an entry: what an unknown name is reported as
        self._entries: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """A decorator that adds its class or function under `name` and returns it unchanged."""

        def add(entry: T) -> T:
            if name in self._entries:
                raise ValueError(f"{self.key}: {name!r} is registered twice")
            self._entries[name] = entry
            return entry

        return add

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def check(self, name: str, key: str | None = None) -> None:
        """A ConfigError naming `key` (default: the axis's key) and the registered names, unless `name` is one."""
        check_choice(key or self.key, name, self._entries)

    def __getitem__(self, name: str) -> T:
        self.check(name)
        return self._entries[name]

    def items(self) -> list[tuple[str, T]]:
        return list(self._entries.items())
