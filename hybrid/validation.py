"""Config checks that run before any work starts, so a bad value fails with its key and range."""

from __future__ import annotations

from collections.abc import Iterable


class ConfigError(ValueError):
    """A config value is outside what the code accepts."""


def check_range(key: str, value: float, low: float | None = None, high: float | None = None) -> None:
    if (low is not None and value < low) or (high is not None and value > high):
        allowed = f"[{'-inf' if low is None else low}, {'inf' if high is None else high}]"
        raise ConfigError(f"config key '{key}' = {value!r} is outside the allowed range {allowed}")


def check_choice(key: str, value: object, allowed: Iterable[object]) -> None:
    allowed = tuple(allowed)
    if value not in allowed:
        raise ConfigError(f"config key '{key}' = {value!r} is not one of {list(allowed)}")
