"""Config checks that run before any work starts, so a bad value fails with its key and range."""

from __future__ import annotations

from collections.abc import Iterable

from hybrid.core.errors import UserError


class ConfigError(UserError, ValueError):
    """A config value is outside what the code accepts."""

    exit_code = 2
    hint = "fix the value on the command line or in conf/ (`--cfg job` prints the composed config)"


def check_range(key: str, value: float, low: float | None = None, high: float | None = None) -> None:
    if (low is not None and value < low) or (high is not None and value > high):
        allowed = f"[{'-inf' if low is None else low}, {'inf' if high is None else high}]"
        raise ConfigError(f"config key '{key}' = {value!r} is outside the allowed range {allowed}")


def check_choice(key: str, value: object, allowed: Iterable[object]) -> None:
    allowed = tuple(allowed)
    if value not in allowed:
        raise ConfigError(f"config key '{key}' = {value!r} is not one of {list(allowed)}")
