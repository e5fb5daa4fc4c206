"""Fixtures shared by every test package."""

from __future__ import annotations

from pathlib import Path

import pytest

# the real-data fixtures live beside the repository (../shared/data), read in place, never copied
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared real-data directory; tests that need it skip (with the reason) where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real-data fixtures not found at {SHARED_DATA}")
    return SHARED_DATA
