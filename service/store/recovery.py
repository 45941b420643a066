"""What start-up and readiness ask of the database: scans left unprocessed by a stop of the
daemon, marking a scan failed, and a check that the database takes a write."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select, update

from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import scan_record
from service.store.records import ScanRecord
from service.store.upsert import Upsert

# The outcome of a stored scan that could not be processed after a restart.
FAILED = "failed"
# The row the write check rewrites (a lease no job takes).
HEALTH_ROW = "health-write-check"


class RecoveryStore(StoreBase):
    """Pending scans (outcome NULL) and the write check of ``/readyz``."""

    def pending_scans(self, *, received_before: datetime, limit: int = 100) -> list[ScanRecord]:
        """Scans stored but never processed, received before ``received_before``, in arrival
        (id) order; at most ``limit`` of them."""
        with self.reading() as s:
            rows = s.scalars(
                select(t.Scan)
                .where(t.Scan.outcome.is_(None), t.Scan.received_at < received_before)
                .order_by(t.Scan.id)
                .limit(limit)
            ).all()
            return [scan_record(r) for r in rows]

    def fail_scan(self, scan_id: int) -> bool:
        """Mark a pending scan ``failed`` (processed, nothing changed); False when it is no
        longer pending."""
        with self.writing() as s:
            res = s.execute(
                update(t.Scan)
                .where(t.Scan.id == scan_id, t.Scan.outcome.is_(None))
                .values(outcome=FAILED, processed_at=self.clock())
                .execution_options(synchronize_session=False)
            )
            return bool(res.rowcount)  # type: ignore[attr-defined]

    def check_write(self, holder: str) -> None:
        """Commit a one-row write (an upsert of a lease row no job takes): raises the
        database's error when it takes no write (full disk, read-only, unreachable)."""
        upsert = Upsert(self.engine.dialect.name, t.JobLease, ["name"], ["holder", "expires_at"])
        with self._writing_core() as conn:
            upsert(conn, {"name": HEALTH_ROW, "holder": holder, "expires_at": self.clock()})
