"""Errors the user can fix, and how every command reports them: one message on stderr, no traceback.

Each kind has its own exit code, so scripts can tell them apart; anything else is a bug and keeps its
traceback (exit code 1). `HYDRA_FULL_ERROR=1` shows the traceback of a user error too.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from typing import TypeVar

DEBUG_ENV = "HYDRA_FULL_ERROR"

F = TypeVar("F", bound=Callable)


class UserError(Exception):
    """An expected failure with a message that says what is wrong, where, and what to do.

    :cvar exit_code: the command's exit status when this error ends it
    :cvar hint: what to do about it, printed under the message
    """

    exit_code = 1
    hint = ""


def debug_requested() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def format_user_error(command: str, error: UserError) -> str:
    lines = [f"{command}: error: {error}"]
    if error.hint:
        lines.append(f"  {error.hint}")
    lines.append(f"  (exit code {error.exit_code}; set {DEBUG_ENV}=1 for the traceback)")
    return "\n".join(lines)


def exit_on_user_error(command: str) -> Callable[[F], F]:
    """Wrap a command's entry function: a `UserError` prints one message and exits with its code.

    `SystemExit` passes through Hydra's job runner and error reporter (they catch `Exception`), so a
    single run and a sweep end the same way: the message once, no traceback, the error's exit code.
    """

    def wrap(func: F) -> F:
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            try:
                return func(*args, **kwargs)
            except UserError as error:
                if debug_requested():
                    raise
                print(format_user_error(command, error), file=sys.stderr, flush=True)
                raise SystemExit(error.exit_code) from None

        return wrapper  # type: ignore[return-value]

    return wrap
