"""Shared fixtures: where the real data lives."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_CARMEN = REPO.parent / "shared" / "data" / "carmen"


@pytest.fixture(scope="session")
def carmen_dir() -> Path:
    """The four real Carmen logs beside the repository; skips when ../shared is absent."""
    if not SHARED_CARMEN.is_dir():
        pytest.skip(f"real logs not found at {SHARED_CARMEN} (../shared is absent)")
    return SHARED_CARMEN
