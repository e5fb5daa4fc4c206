"""One quiet console for the entry points: each log line once, third-party adverts and known deprecation
noise dropped where it is emitted, our own lines kept."""

from __future__ import annotations

import logging
import warnings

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
