"""Fixtures of the service tests: one-line variants of ``tests.support.make_client``, and the
database backends (SQLite always; PostgreSQL when ROOMREC_TEST_PG_URL is set)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service import db
from service.store import Store
from tests.support import PG_URL_ENV, FakeClock, make_client, postgres_schema, sqlite_url


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with make_client(tmp_path) as c:
        yield c


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def clocked_client(tmp_path: Path, clock: FakeClock) -> Iterator[TestClient]:
    with make_client(tmp_path, clock=clock) as c:
        yield c


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A database URL for the store and job tests, on each backend."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path)
        return
    base = os.environ.get(PG_URL_ENV)
    if not base:
        pytest.skip(f"PostgreSQL tests need {PG_URL_ENV} (e.g. postgresql+psycopg://...)")
    with postgres_schema(base) as url:
        yield url


@pytest.fixture
def store(db_url: str, clock: FakeClock) -> Iterator[Store]:
    """A migrated store on each backend, on the test's fake clock."""
    engine = db.make_engine(db_url)
    db.upgrade(engine)
    yield Store(engine, clock=clock)
    engine.dispose()
