"""Rooms and their annotations."""

from __future__ import annotations

from sqlalchemy import delete, select

from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import annotation_record, room_model, room_record
from service.store.errors import Conflict, NotFound
from service.store.records import AnnotationRecord, RoomRecord, RoomState


def _unknown_room(room_id: int) -> NotFound:
    return NotFound(f"room {room_id} does not exist; GET /v1/rooms lists the rooms")


class RoomStore(StoreBase):
    """Listing, reading, renaming and deleting rooms; their annotations."""

    def list_rooms(self, *, include_merged: bool = False) -> list[RoomRecord]:
        with self.reading() as s:
            q = select(t.Room).order_by(t.Room.id)
            if not include_merged:
                q = q.where(t.Room.merged_into.is_(None))
            return [room_record(r) for r in s.scalars(q).all()]

    def get_room(self, room_id: int) -> RoomState:
        """One room (merged or not) with its record and its model."""
        with self.reading() as s:
            row = s.get(t.Room, room_id)
            if row is None:
                raise _unknown_room(room_id)
            return RoomState.of(room_record(row), room_model(row))

    def rename_room(self, room_id: int, name: str | None) -> RoomRecord:
        with self.writing() as s:
            row = s.get(t.Room, room_id)
            if row is None:
                raise _unknown_room(room_id)
            row.name = name
            row.updated_at = self.clock()
            s.flush()
            return room_record(row)

    def delete_room(self, room_id: int) -> None:
        """Delete a room and the rooms merged into it (they are the same place)."""
        with self.writing() as s:
            row = s.get(t.Room, room_id)
            if row is None:
                raise _unknown_room(room_id)
            absorbed = s.scalars(select(t.Room.id).where(t.Room.merged_into == room_id)).all()
            s.execute(delete(t.Room).where(t.Room.merged_into == room_id))
            s.delete(row)
        self.models.drop([room_id, *absorbed])

    def annotations(self, room_id: int) -> list[AnnotationRecord]:
        """The room's annotations, room frame (a prebuilt statement: the per-scan path asks)."""
        with self._reading_core() as conn:
            rows = conn.execute(self._sql.annotations, {"room_id": room_id}).all()
        return [AnnotationRecord(*row) for row in rows]

    def add_annotation(
        self, room_id: int, *, kind: str, label: str, x: float, y: float
    ) -> AnnotationRecord:
        with self.writing() as s:
            room = s.get(t.Room, room_id)
            if room is None:
                raise _unknown_room(room_id)
            if room.merged_into is not None:
                raise Conflict(
                    f"room {room_id} was merged into room {room.merged_into}; "
                    f"annotate room {room.merged_into} instead"
                )
            row = t.Annotation(
                room_id=room_id, kind=kind, label=label, x=x, y=y, created_at=self.clock()
            )
            s.add(row)
            s.flush()
            return annotation_record(row)

    def delete_annotation(self, room_id: int, annotation_id: int) -> None:
        with self.writing() as s:
            row = s.get(t.Annotation, annotation_id)
            if row is None or row.room_id != room_id:
                raise NotFound(f"room {room_id} has no annotation {annotation_id}")
            s.delete(row)
