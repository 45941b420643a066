"""Look-alikes (the places each room's model fits that are not the same place, written by the
merge job, read by lost-mode recognition) and merge candidates (pairs of rooms a recognition
found to be one place, tried by the next merge pass)."""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import delete, func, select

from roomrec_core import Pose2
from roomrec_core.same_place import LookAlike, SamePlace
from service.store import tables as t
from service.store.base import StoreBase
from service.store.errors import NotFound


@dataclass(frozen=True)
class LookAlikeRecord:
    """One stored look-alike of ``room_id``: ``other_from_room`` maps its frame into
    ``other_room_id``'s where the two look alike; ``share`` of the smaller model matched."""

    room_id: int
    other_room_id: int
    other_from_room: Pose2
    share: float
    found_at: datetime


class _Known:
    """Every room's look-alikes as ``decide`` takes them, kept until the table changes (its
    row count and highest id: a write by any daemon changes them)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.stamp: tuple[int, int] | None = None
        self.by_room: dict[int, tuple[LookAlike, ...]] = {}


class LookAlikeStore(StoreBase):
    """What the merge job writes and lost-mode recognition reads about look-alike places."""

    _known_cache: _Known | None = None

    def replace_look_alikes(self, found: Mapping[int, Sequence[LookAlike]]) -> int:
        """Replace every record by ``found`` (room id -> its look-alikes, in one transaction);
        the number of records written. Rooms no longer active are skipped."""
        now = self.clock()
        with self.writing() as s:
            active = set(s.scalars(select(t.Room.id).where(t.Room.merged_into.is_(None))))
            s.execute(delete(t.LookAlike))
            rows = [
                t.LookAlike(
                    room_id=rid,
                    other_room_id=a.room_id,
                    **_columns(a.room_from_other.inverse()),
                    share=a.overlap,
                    found_at=now,
                )
                for rid, alikes in sorted(found.items())
                if rid in active
                for a in alikes
                if a.room_id in active
            ]
            s.add_all(rows)
        return len(rows)

    def look_alikes_of(self, room_id: int) -> list[LookAlikeRecord]:
        """The stored look-alikes of one room, best share first; ``NotFound`` for no room."""
        with self.reading() as s:
            if s.get(t.Room, room_id) is None:
                raise NotFound(f"room {room_id} does not exist")
            rows = s.scalars(
                select(t.LookAlike)
                .where(t.LookAlike.room_id == room_id)
                .order_by(t.LookAlike.share.desc(), t.LookAlike.id)
            ).all()
            return [
                LookAlikeRecord(
                    r.room_id, r.other_room_id, Pose2(r.tx, r.ty, r.ttheta), r.share, r.found_at
                )
                for r in rows
            ]

    def known_look_alikes(self) -> dict[int, tuple[LookAlike, ...]]:
        """Every room's look-alikes for ``decide``; read again only when the table changed
        (one small query otherwise)."""
        if self._known_cache is None:
            self._known_cache = _Known()
        known = self._known_cache
        with self.reading() as s:
            n, top = s.execute(select(func.count(), func.max(t.LookAlike.id))).one()
            stamp = (int(n), int(top or 0))
            with known.lock:
                if known.stamp == stamp:
                    return known.by_room
            rows = s.scalars(select(t.LookAlike).order_by(t.LookAlike.id)).all()
            by_room: dict[int, list[LookAlike]] = {}
            for r in rows:
                other_from_room = Pose2(r.tx, r.ty, r.ttheta)
                alike = LookAlike(r.other_room_id, other_from_room.inverse(), r.share)
                by_room.setdefault(r.room_id, []).append(alike)
        with known.lock:
            known.stamp, known.by_room = stamp, {k: tuple(v) for k, v in by_room.items()}
            return known.by_room

    # ---- merge candidates ------------------------------------------------------------

    def add_merge_candidates(self, pairs: Sequence[SamePlace]) -> None:
        """Record pairs a recognition found to be one place, for the next merge pass."""
        now = self.clock()
        with self.writing() as s:
            for p in pairs:
                s.add(
                    t.MergeCandidate(
                        room_id=p.room_id,
                        other_room_id=p.other_id,
                        **_columns(p.room_from_other),
                        found_at=now,
                    )
                )

    def take_merge_candidates(self) -> list[SamePlace]:
        """Every recorded candidate pair, oldest first, removed from the table."""
        with self.writing() as s:
            rows = s.scalars(select(t.MergeCandidate).order_by(t.MergeCandidate.id)).all()
            pairs = [
                SamePlace(r.room_id, r.other_room_id, Pose2(r.tx, r.ty, r.ttheta)) for r in rows
            ]
            s.execute(delete(t.MergeCandidate))
        return pairs


def _columns(p: Pose2) -> dict[str, float]:
    return {"tx": p.x, "ty": p.y, "ttheta": p.theta}
