"""Shared fixtures: where the real data lives."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_CARMEN = REPO.parent / "shared" / "data" / "carmen"
COMMITTED_INTEL = REPO / "examples" / "intel-corrected.log.gz"


def carmen_log_path(name: str, shared: Path = SHARED_CARMEN) -> Path | None:
    """The ``NAME-corrected.log.gz`` of a building, or None when it is not here.

    The four real logs are read from ``shared`` (``../shared/data/carmen``); the intel log is
    also committed (``examples/``), and that copy serves when ``shared`` lacks it.
    """
    path = shared / f"{name}-corrected.log.gz"
    if path.is_file():
        return path
    if name == "intel" and COMMITTED_INTEL.is_file():
        return COMMITTED_INTEL
    return None


@pytest.fixture(scope="session")
def carmen_log() -> Callable[[str], Path]:
    """``carmen_log(name)``: a real log by building name; skips when it is absent.

    ``intel`` never skips (the committed copy, see :func:`carmen_log_path`); ``aces``,
    ``csail`` and ``freiburg-101`` skip when ``../shared`` is absent.
    """

    def log(name: str) -> Path:
        path = carmen_log_path(name)
        if path is None:
            pytest.skip(f"real log {name}-corrected.log.gz not found at {SHARED_CARMEN}")
        return path

    return log


@pytest.fixture(scope="session")
def intel_log(carmen_log: Callable[[str], Path]) -> Path:
    """The intel log: from ``../shared`` when present, else the committed ``examples/`` copy."""
    return carmen_log("intel")
