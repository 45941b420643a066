"""Fixtures of the service tests: one client builder, one-line variants, and the database
backends (SQLite always; PostgreSQL when ROOMREC_TEST_PG_URL is set)."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, select, text
from sqlalchemy.engine import Engine, make_url

from service import tables
from service.app import create_app
from service.settings import Settings

PG_URL_ENV = "ROOMREC_TEST_PG_URL"
T0 = datetime(2026, 1, 5, 8, 0, 0, tzinfo=UTC)


class FakeClock:
    """A settable clock for the daemon (timezone-aware UTC)."""

    def __init__(self, start: datetime = T0) -> None:
        self.now = start

    def __call__(self) -> datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += timedelta(seconds=seconds)


def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'roomrec.db'}"


@contextmanager
def make_client(
    tmp_path: Path,
    *,
    clock: Callable[[], datetime] | None = None,
    raise_server_exceptions: bool = True,
    **settings: Any,
) -> Iterator[TestClient]:
    """A TestClient over a fresh app; jobs are off unless asked for; SQLite in tmp_path."""
    options: dict[str, Any] = {
        "db_url": sqlite_url(tmp_path),
        "merge_interval_s": 0,
        "decay_interval_s": 0,
    }
    options.update(settings)
    kwargs = {"clock": clock} if clock is not None else {}
    app = create_app(Settings(**options), **kwargs)
    with TestClient(app, raise_server_exceptions=raise_server_exceptions) as client:
        yield client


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


@contextmanager
def postgres_schema(base_url: str) -> Iterator[str]:
    """A URL whose connections use a fresh schema (dropped afterwards)."""
    schema = f"t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(base_url)
    with admin.begin() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = make_url(base_url).update_query_dict({"options": f"-csearch_path={schema}"})
    try:
        yield url.render_as_string(hide_password=False)
    finally:
        with admin.begin() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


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


def dump(engine: Engine) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table (sorted by primary key), to compare before and after."""
    out: dict[str, list[tuple[Any, ...]]] = {}
    with engine.connect() as conn:
        for table in tables.Base.metadata.sorted_tables:
            rows = conn.execute(select(table).order_by(*table.primary_key.columns)).all()
            out[table.name] = [tuple(r) for r in rows]
    return out


def app_engine(client: TestClient) -> Engine:
    engine: Engine = client.app.state.roomrec.engine  # type: ignore[attr-defined]
    return engine
