"""Fixtures shared by every test package."""

from __future__ import annotations

from pathlib import Path

import pytest

# the real-data fixtures live beside the repository (../shared/data), read in place, never copied
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
REPO = Path(__file__).resolve().parents[1]
TRACKING_LEFTOVERS = ("mlruns", "mlartifacts", "mlflow.db")  # what a stray MLflow client writes to its cwd


@pytest.fixture(scope="session", autouse=True)
def checkout_gains_no_tracking_store():
    """Every MLflow test keeps its store and its artifacts in its own temporary directory: after the
    session the checkout holds no tracking store that it did not hold before."""
    before = {name for name in TRACKING_LEFTOVERS if (REPO / name).exists()}
    yield
    gained = [name for name in TRACKING_LEFTOVERS if (REPO / name).exists() and name not in before]
    assert not gained, f"the test session left {gained} in the checkout {REPO}"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared real-data directory; tests that need it skip (with the reason) where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real-data fixtures not found at {SHARED_DATA}")
    return SHARED_DATA
