"""What every part of the store shares: the engine, the clock, transactions, the model cache
and the prebuilt statements of the per-scan path."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy import Connection, Engine
from sqlalchemy.orm import Session, sessionmaker

from service.db import WRITE_OPTION
from service.store.cache import ModelCache
from service.store.records import Clock, utc_now
from service.store.statements import ScanStatements


class StoreBase:
    """Persistence of the world model over one SQLAlchemy engine.

    Every public method is one transaction. Two kinds: ORM sessions for the rarely used
    reads and writes, and SQLAlchemy Core connections with prebuilt statements
    (:class:`ScanStatements`) for the per-scan path.

    Parameters
    ----------
    engine : Engine
        A migrated database.
    clock : callable, optional
        Returns the current time (timezone-aware); the system clock by default.
    """

    def __init__(self, engine: Engine, *, clock: Clock = utc_now) -> None:
        self.engine = engine
        self.clock = clock
        self.models = ModelCache()
        self._write_engine = engine.execution_options(**{WRITE_OPTION: True})
        self._read = sessionmaker(engine, expire_on_commit=False)
        self._write = sessionmaker(self._write_engine, expire_on_commit=False)
        self._sql = ScanStatements(engine.dialect)

    @contextmanager
    def reading(self) -> Iterator[Session]:
        """A read transaction on an ORM session."""
        with self._read() as session, session.begin():
            yield session

    @contextmanager
    def writing(self) -> Iterator[Session]:
        """A write transaction on an ORM session (``BEGIN IMMEDIATE`` on SQLite)."""
        with self._write() as session, session.begin():
            yield session

    @contextmanager
    def _reading_core(self) -> Iterator[Connection]:
        """A read transaction on a Core connection (the per-scan path)."""
        with self.engine.begin() as conn:
            yield conn

    @contextmanager
    def _writing_core(self) -> Iterator[Connection]:
        """A write transaction on a Core connection (``BEGIN IMMEDIATE`` on SQLite)."""
        with self._write_engine.begin() as conn:
            yield conn
