"""The console filters act where the noise is emitted, and let every other line through once; the progress
bars show on a terminal, for phases that take a while."""

from __future__ import annotations

import io
import logging
import sys
import warnings

import pytest

from hybrid.core import console
from hybrid.core.console import PROGRESS_ENV, progress, quiet_console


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


class _Terminal(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


@pytest.mark.parametrize(("tty", "forced", "shown"), [(True, "", True), (False, "", False), (False, "1", True)])
def test_progress_bars_are_for_terminals_unless_forced(monkeypatch, tty, forced, shown):
    terminal = _Terminal(tty)
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setenv(PROGRESS_ENV, forced)
    monkeypatch.setattr(console, "PROGRESS_DELAY_S", 0.0)
    assert list(progress(range(3), desc="PPO transformer_kin/seed0", unit="step")) == [0, 1, 2]
    text = terminal.getvalue()
    assert ("PPO transformer_kin/seed0: 100%|" in text and "| 3/3 [" in text) is shown, text
    monkeypatch.setenv(PROGRESS_ENV, "0")
    with progress(desc="off", total=2, enabled=True) as bar:
        bar.update(2)
    assert "off" not in terminal.getvalue()  # "0" turns them off even on a terminal


def test_a_phase_shorter_than_the_delay_prints_no_bar(monkeypatch):
    terminal = _Terminal(True)
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.delenv(PROGRESS_ENV, raising=False)
    for _ in progress(range(100), desc="quick"):  # the default delay: far longer than this loop
        pass
    with progress(desc="asked for none", total=1, enabled=False, delay=0) as bar:
        bar.update()
    assert terminal.getvalue() == ""
