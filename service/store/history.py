"""A room's history: every version of its model with the change that made it, written in the
transaction of the change (a scan merged, a room founded, a merge, decay), and read back with
the merges the room took part in."""

from __future__ import annotations

import json

from sqlalchemy import func, or_, select

from roomrec_core import Pose2
from service.store import cursors
from service.store import tables as t
from service.store.base import StoreBase
from service.store.errors import NotFound
from service.store.pages import (
    Page,
    RoomHistory,
    RoomVersionRecord,
)
from service.store.records import (
    MergeRecord,
    ModelChange,
)

VERSIONS = "room versions"


class HistoryStore(StoreBase):
    """Reading a room's history."""

    def room_history(self, room_id: int, limit: int, cursor: str | None = None) -> RoomHistory:
        """Room ``room_id``'s versions, newest first, ``limit`` of them after the cursor,
        and its merges; ``NotFound`` for an unknown room, ``Invalid`` for a cursor this
        list did not give."""
        after = cursors.decode_int(VERSIONS, cursor)
        v = t.RoomVersion
        page = select(v).where(v.room_id == room_id)
        if after is not None:
            page = page.where(v.id < after)
        with self.reading() as s:
            room = s.get(t.Room, room_id)
            if room is None:
                raise NotFound(f"room {room_id} does not exist; GET /v1/rooms lists the rooms")
            rows = s.scalars(page.order_by(v.id.desc()).limit(limit + 1)).all()
            count = s.scalar(select(func.count()).select_from(v).where(v.room_id == room_id))
            versions = [(r.id, _version(r)) for r in rows[:limit]]
            merges = s.scalars(
                select(t.Merge)
                .where(or_(t.Merge.survivor_id == room_id, t.Merge.absorbed_id == room_id))
                .order_by(t.Merge.id)
            ).all()
            merge_records = [merge_record(m) for m in merges]
            merged_into = room.merged_into
        more = len(rows) > limit
        next_cursor = cursors.encode(VERSIONS, versions[-1][0]) if more else None
        return RoomHistory(
            room_id=room_id,
            merged_into=merged_into,
            versions=Page(tuple(r for _, r in versions), count or 0, next_cursor),
            merges=tuple(m for m in merge_records if m.survivor == room_id),
            absorbed_by=next((m for m in merge_records if m.absorbed == room_id), None),
        )


def merge_record(row: t.Merge) -> MergeRecord:
    return MergeRecord(
        survivor=row.survivor_id,
        absorbed=row.absorbed_id,
        survivor_origin_scan_id=row.survivor_origin_scan_id,
        absorbed_origin_scan_id=row.absorbed_origin_scan_id,
        transform=Pose2(row.tx, row.ty, row.ttheta),
        at=row.at,
    )


def _version(row: t.RoomVersion) -> RoomVersionRecord:
    return RoomVersionRecord(
        version=row.version,
        at=row.at,
        n_points=row.n_points,
        total_weight=row.total_weight,
        change=ModelChange(
            cause=row.cause,
            scan_ids=tuple(int(i) for i in json.loads(row.scan_ids)),
            other_room_id=row.other_room_id,
            pruned_points=row.pruned_points,
        ),
    )
