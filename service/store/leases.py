"""Job leases: one run of a job at a time across every daemon on the database.

PostgreSQL: a session advisory lock (``pg_try_advisory_lock``) keyed by a stable hash of the
schema and the job's name, on a connection held for the run; the server drops it when the
holder's connection goes (a killed daemon). The ``job_leases`` row only names the holder; a
second, brief advisory lock (the job's *name lock*) is held while the job lock is taken or
given up together with its row, so that a run refused the job always reads who holds it.

SQLite: a row in ``job_leases`` whose ``expires_at`` is computed by the database's clock
(``strftime('now')``), renewed by its holder while the job runs, released only by its holder
and never taken again by it (each run is its own holder); a dead holder's lease expires
``ttl_s`` after its last renewal.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol

from sqlalchemy import Connection, text
from sqlalchemy.exc import IntegrityError

from service.store.base import StoreBase
from service.store.errors import JobBusy

log = logging.getLogger("roomrec.store.leases")

# SQLite: the database's clock, in SQLAlchemy's storage format of a DateTime (microseconds).
_DB_NOW = "strftime('%Y-%m-%d %H:%M:%f', 'now') || '000'"
_DB_EXPIRES = "strftime('%Y-%m-%d %H:%M:%f', 'now', :ttl) || '000'"


class JobHold(Protocol):
    """A job's lease, held by one run."""

    def renew(self) -> bool:
        """Keep the lease; False when it was lost (the run must stop)."""
        ...

    def release(self) -> None:
        """Give the lease up (only this run's)."""
        ...


def advisory_key(schema: str, job: str) -> int:
    """A stable signed 64-bit key for ``pg_try_advisory_lock``: the same in every daemon."""
    digest = hashlib.sha256(f"roomrec:{schema}:{job}".encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)


class _AdvisoryHold:
    """A PostgreSQL advisory lock on its own connection (autocommit)."""

    def __init__(self, conn: Connection, key: int, name_key: int, job: str) -> None:
        self.conn, self.key, self.name_key, self.job = conn, key, name_key, job

    def renew(self) -> bool:
        try:  # the lock lives as long as the session: a live connection still holds it
            return bool(self.conn.scalar(text("SELECT 1")))
        except Exception:
            log.exception("the connection holding a job's lock is gone")
            return False

    def release(self) -> None:
        try:
            with _name_lock(self.conn, self.name_key):
                self.conn.execute(text("DELETE FROM job_leases WHERE name = :n"), {"n": self.job})
                self.conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": self.key})
            self.conn.close()
        except Exception:
            self.conn.invalidate()  # never hand a connection that may hold the lock back


class _RowHold:
    """A SQLite lease row of one holder, its expiry on the database's clock."""

    def __init__(self, store: LeaseStore, job: str, holder: str, ttl_s: float) -> None:
        self.store, self.job, self.holder, self.ttl_s = store, job, holder, ttl_s

    def renew(self) -> bool:
        sql = text(
            f"UPDATE job_leases SET expires_at = {_DB_EXPIRES} WHERE name = :n AND holder = :h"
        )
        try:
            with self.store._writing_core() as conn:
                res = conn.execute(sql, {"n": self.job, "h": self.holder, "ttl": _ttl(self.ttl_s)})
            return res.rowcount == 1
        except Exception:
            log.exception("could not renew the lease of job %s", self.job)
            return False

    def release(self) -> None:
        with self.store._writing_core() as conn:
            conn.execute(
                text("DELETE FROM job_leases WHERE name = :n AND holder = :h"),
                {"n": self.job, "h": self.holder},
            )


@contextmanager
def _name_lock(conn: Connection, name_key: int) -> Iterator[None]:
    """Hold a job's name lock on ``conn`` (autocommit) for the statements inside."""
    conn.execute(text("SELECT pg_advisory_lock(:k)"), {"k": name_key})
    try:
        yield
    finally:
        conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": name_key})


def _ttl(ttl_s: float) -> str:
    return f"+{float(ttl_s):.3f} seconds"


class LeaseStore(StoreBase):
    """Taking a job's lease (see the module)."""

    def take_job(self, job: str, holder: str, *, ttl_s: float) -> JobHold:
        """Hold job ``job`` for ``holder`` (one run); ``JobBusy`` naming the current holder
        when another run holds it (this holder's earlier runs included)."""
        if self.engine.dialect.name == "postgresql":
            return self._take_advisory(job, holder)
        return self._take_row(job, holder, ttl_s)

    def job_holder(self, job: str) -> str | None:
        """Who holds (or last held) job ``job``'s lease, when known."""
        with self._reading_core() as conn:
            found = conn.scalar(text("SELECT holder FROM job_leases WHERE name = :n"), {"n": job})
        return None if found is None else str(found)

    def _take_advisory(self, job: str, holder: str) -> JobHold:
        conn = self.engine.connect().execution_options(isolation_level="AUTOCOMMIT")
        try:
            schema = str(conn.scalar(text("SELECT current_schema()")))
            key, name_key = advisory_key(schema, job), advisory_key(schema, f"{job}:holder")
            with _name_lock(conn, name_key):
                if not conn.scalar(text("SELECT pg_try_advisory_lock(:k)"), {"k": key}):
                    busy = JobBusy(job, self.job_holder(job))
                else:
                    busy = None
                    conn.execute(text("DELETE FROM job_leases WHERE name = :n"), {"n": job})
                    conn.execute(
                        text(
                            "INSERT INTO job_leases (name, holder, expires_at) "
                            "VALUES (:n, :h, CURRENT_TIMESTAMP)"
                        ),
                        {"n": job, "h": holder},
                    )
            if busy is not None:
                conn.close()
                raise busy
        except JobBusy:
            raise
        except Exception:
            conn.invalidate()
            raise
        return _AdvisoryHold(conn, key, name_key, job)

    def _take_row(self, job: str, holder: str, ttl_s: float) -> JobHold:
        values = {"n": job, "h": holder, "ttl": _ttl(ttl_s)}
        take = text(
            f"UPDATE job_leases SET holder = :h, expires_at = {_DB_EXPIRES} "
            f"WHERE name = :n AND expires_at < {_DB_NOW}"
        )
        insert = text(
            f"INSERT INTO job_leases (name, holder, expires_at) VALUES (:n, :h, {_DB_EXPIRES})"
        )
        try:
            with self._writing_core() as conn:
                if conn.execute(take, values).rowcount != 1:
                    conn.execute(insert, values)  # IntegrityError: a live lease is there
        except IntegrityError:
            raise JobBusy(job, self.job_holder(job)) from None
        return _RowHold(self, job, holder, ttl_s)
