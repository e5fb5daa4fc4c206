"""One quiet console for the entry points: each log line once, third-party adverts and known deprecation
noise dropped where it is emitted, our own lines kept, and one labelled progress bar per long phase."""

from __future__ import annotations

import logging
import os
import sys
import warnings
from collections.abc import Iterable
from typing import Any, TypeVar

from tqdm import tqdm

T = TypeVar("T")

# (logger, start of the message) pairs that tell a user nothing about this run
ADVERTS = (("lightning.pytorch.utilities.rank_zero", "💡 Tip:"),)
# deprecations inside third-party code that a user of this package can do nothing about
THIRD_PARTY_DEPRECATIONS = (r"`isinstance\(treespec, LeafSpec\)` is deprecated",)
# one-time store set-up chatter (mlflow's migrations, alembic's steps)
CHATTY_LOGGERS = ("mlflow.store.db.utils", "alembic")


class _DropPrefix(logging.Filter):
    def __init__(self, prefix: str) -> None:
        super().__init__()
        self.prefix = prefix

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith(self.prefix)


def quiet_console() -> None:
    """Lightning's package logger prints every record through its own handler (added when Lightning is
    imported) and passes it on to the root handler Hydra installed: it stops passing it on, so each of
    its lines prints once, in Lightning's format, without importing Lightning before a stage needs it."""
    logging.getLogger("lightning").propagate = False
    for name, prefix in ADVERTS:
        logging.getLogger(name).addFilter(_DropPrefix(prefix))
    for message in THIRD_PARTY_DEPRECATIONS:
        warnings.filterwarnings("ignore", message=message)
    for name in CHATTY_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)


# every phase's bar: the same columns, on stderr, shown only once the phase has taken this long
PROGRESS_DELAY_S = 2.0
PROGRESS_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_fmt}{postfix}]"
PROGRESS_ENV = "HYBRID_PROGRESS"  # "1" forces the bars on (a log file one wants them in), "0" off


def progress_enabled() -> bool:
    """Bars on a terminal only: in a log file or a CI console each redraw would be a line of its own."""
    forced = os.environ.get(PROGRESS_ENV, "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    return sys.stderr.isatty()


def progress(
    iterable: Iterable[T] | None = None,
    *,
    desc: str,
    total: float | None = None,
    unit: str = "it",
    leave: bool = True,
    enabled: bool = True,
    tqdm_class: type[tqdm] = tqdm,
    **kwargs: Any,
) -> tqdm:
    """The labelled progress bar of one phase (data, DL training, PPO, rollouts, prediction, evaluation),
    so every phase looks alike: a bar appears once the phase has run `PROGRESS_DELAY_S`, so short
    phases print nothing, and never off a terminal (`progress_enabled`). `enabled=False` turns it off
    for a caller that asked for no output."""
    return tqdm_class(
        iterable,
        desc=desc,
        total=total,
        unit=unit,
        leave=leave,
        disable=not (enabled and progress_enabled()),
        delay=kwargs.pop("delay", PROGRESS_DELAY_S),
        bar_format=PROGRESS_FORMAT,
        dynamic_ncols=True,
        file=sys.stderr,
        **kwargs,
    )
