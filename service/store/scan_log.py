"""Stored scans as the API and the dashboard read them: one scan (with its report: its
decision's candidates, the discriminating places, the latency), and the paged, filtered list
of scans."""

from __future__ import annotations

from typing import Any

from sqlalchemy import ColumnElement, func, select

from service.store import cursors
from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import pose, scan_record
from service.store.errors import NotFound
from service.store.pages import (
    Page,
    ScanFilter,
    ScanSummary,
)
from service.store.records import (
    ScanRecord,
)

SCANS = "scans"
PENDING = "pending"  # the outcome filter's word for a scan not processed yet

_SUMMARY = (
    t.Scan.id,
    t.Scan.robot_id,
    t.Scan.taken_at,
    t.Scan.received_at,
    t.Scan.processed_at,
    t.Scan.mode,
    t.Scan.outcome,
    t.Scan.room_id,
    t.Scan.pose_x,
    t.Scan.pose_y,
    t.Scan.pose_theta,
    t.Scan.matched_fraction,
    t.Scan.variance,
    t.Scan.latency_ms,
    t.Scan.n_features,
    t.Scan.merge_state,
)


class ScanLogStore(StoreBase):
    """Reading stored scans."""

    def get_scan(self, scan_id: int) -> ScanRecord:
        with self.reading() as s:
            row = s.get(t.Scan, scan_id)
            if row is None:
                raise NotFound(f"scan {scan_id} does not exist")
            return scan_record(row)

    def recent_scans(self, limit: int = 20) -> list[ScanRecord]:
        with self.reading() as s:
            rows = s.scalars(select(t.Scan).order_by(t.Scan.id.desc()).limit(limit)).all()
            return [scan_record(r) for r in rows]

    def list_scans(
        self, where: ScanFilter, limit: int, cursor: str | None = None
    ) -> Page[ScanSummary]:
        """The scans ``where`` selects, newest (highest id) first, ``limit`` of them after
        the cursor; ``Invalid`` for a cursor this list did not give."""
        after = cursors.decode_int(SCANS, cursor)
        conditions = _conditions(where)
        page = select(*_SUMMARY).where(*conditions)
        if after is not None:
            page = page.where(t.Scan.id < after)
        page = page.order_by(t.Scan.id.desc()).limit(limit + 1)
        with self.reading() as s:
            rows = s.execute(page).all()
            count = s.scalar(select(func.count()).select_from(t.Scan).where(*conditions)) or 0
        items = tuple(_summary(row) for row in rows[:limit])
        more = len(rows) > limit
        return Page(items, count, cursors.encode(SCANS, items[-1].id) if more else None)


def _conditions(where: ScanFilter) -> list[ColumnElement[bool]]:
    scan = t.Scan
    conditions: list[ColumnElement[bool]] = []
    if where.robot_id is not None:
        conditions.append(scan.robot_id == where.robot_id)
    if where.outcome == PENDING:
        conditions.append(scan.outcome.is_(None))
    elif where.outcome is not None:
        conditions.append(scan.outcome == where.outcome)
    if where.room_id is not None:
        conditions.append(scan.room_id == where.room_id)
    if where.since is not None:
        conditions.append(scan.taken_at >= where.since)
    if where.until is not None:
        conditions.append(scan.taken_at < where.until)
    return conditions


def _summary(row: Any) -> ScanSummary:
    return ScanSummary(
        id=row.id,
        robot_id=row.robot_id,
        taken_at=row.taken_at,
        received_at=row.received_at,
        processed_at=row.processed_at,
        mode=row.mode,
        outcome=row.outcome,
        room_id=row.room_id,
        pose=pose(row.pose_x, row.pose_y, row.pose_theta),
        matched_fraction=row.matched_fraction,
        variance=row.variance,
        latency_ms=row.latency_ms,
        n_features=row.n_features,
        merge_state=row.merge_state,
    )
