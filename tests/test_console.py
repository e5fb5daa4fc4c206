"""The console filters act where the noise is emitted, and let every other line through once."""

from __future__ import annotations

import logging
import warnings

import pytest

from hybrid.console import quiet_console


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.fixture
def restored_logging():
    """quiet_console changes process-wide logging state: put it back after the test."""
    lightning = logging.getLogger("lightning")
    rank_zero = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    chatty = logging.getLogger("mlflow.store.db.utils")
    saved = (lightning.propagate, list(rank_zero.filters), rank_zero.level, chatty.level)
    with warnings.catch_warnings():
        yield
    lightning.propagate, rank_zero.filters = saved[0], saved[1]
    rank_zero.setLevel(saved[2])
    chatty.setLevel(saved[3])


def test_adverts_and_third_party_deprecations_are_dropped_and_the_rest_kept(restored_logging):
    warnings.simplefilter("always")  # every warning shows, unless a filter of quiet_console drops it
    quiet_console()
    assert logging.getLogger("lightning").propagate is False  # its own handler prints it; the root does not again
    rank_zero = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    seen = _Collect()
    rank_zero.addHandler(seen)
    rank_zero.setLevel(logging.INFO)  # as Lightning sets its package logger when imported
    try:
        rank_zero.info("💡 Tip: For seamless cloud logging, try installing litlogger")
        rank_zero.info("GPU available: False, used: False")
    finally:
        rank_zero.removeHandler(seen)
    assert seen.messages == ["GPU available: False, used: False"]
    with warnings.catch_warnings(record=True) as caught:  # keeps the filters, records what passes them
        warnings.warn("`isinstance(treespec, LeafSpec)` is deprecated, use ...", DeprecationWarning, stacklevel=1)
        warnings.warn("our own deprecation", DeprecationWarning, stacklevel=1)
    assert [str(w.message) for w in caught] == ["our own deprecation"]
    assert not logging.getLogger("mlflow.store.db.utils").isEnabledFor(logging.INFO)
