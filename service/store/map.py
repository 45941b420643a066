"""The topological map's edges, and the robots."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from roomrec_core import world
from roomrec_core.tracking import EdgeTransform
from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import decode_track, edge_record, edge_transform, pose, room_record
from service.store.errors import Conflict, Invalid, NotFound
from service.store.records import EdgeRecord, RobotRecord, RoomRecord


class MapStore(StoreBase):
    """The map (active rooms and edges) and where each robot is."""

    def world_map(self) -> tuple[list[RoomRecord], list[EdgeRecord]]:
        with self.reading() as s:
            rooms = s.scalars(
                select(t.Room).where(t.Room.merged_into.is_(None)).order_by(t.Room.id)
            ).all()
            edges = s.scalars(select(t.Edge).order_by(t.Edge.id)).all()
            return [room_record(r) for r in rooms], [edge_record(e) for e in edges]

    def edge_transforms(self) -> list[EdgeTransform]:
        """Every edge whose transform has been measured, for the tracker's checks."""
        with self._reading_core() as conn:
            rows = conn.execute(self._sql.edges).all()
        return [tf for tf in (edge_transform(*row) for row in rows) if tf is not None]

    def add_edge(self, a: int, b: int, kind: str) -> EdgeRecord:
        if a == b:
            raise Invalid(f"an edge needs two different rooms, got a = b = {a}")
        lo, hi = world.normalize_edge(a, b)
        now = self.clock()
        try:
            with self.writing() as s:
                for rid in (lo, hi):
                    room = s.get(t.Room, rid)
                    if room is None:
                        raise Invalid(f"room {rid} does not exist; GET /v1/rooms lists the rooms")
                    if room.merged_into is not None:
                        raise Invalid(
                            f"room {rid} was merged into room {room.merged_into}; use that id"
                        )
                exists = s.scalar(
                    select(t.Edge.id).where(t.Edge.a == lo, t.Edge.b == hi, t.Edge.kind == kind)
                )
                if exists is not None:
                    raise Conflict(f"edge {exists} already connects rooms {lo} and {hi} ({kind})")
                row = t.Edge(a=lo, b=hi, kind=kind, traversals=0, created_at=now, updated_at=now)
                s.add(row)
                s.flush()
                return edge_record(row)
        except IntegrityError as exc:
            raise Conflict(f"an edge already connects rooms {lo} and {hi} ({kind})") from exc

    def delete_edge(self, edge_id: int) -> None:
        with self.writing() as s:
            row = s.get(t.Edge, edge_id)
            if row is None:
                raise NotFound(f"edge {edge_id} does not exist; GET /v1/map lists the edges")
            s.delete(row)

    def get_robot(self, robot_id: str) -> RobotRecord:
        with self.reading() as s:
            row = s.get(t.Robot, robot_id)
            if row is None:
                raise NotFound(f"robot {robot_id!r} has not sent a scan yet")
            return RobotRecord(
                robot_id=row.robot_id,
                room_id=row.room_id,
                pose=pose(row.pose_x, row.pose_y, row.pose_theta),
                last_scan_id=row.last_scan_id,
                updated_at=row.updated_at,
                hypotheses=decode_track(row.track, None, None).hypotheses,
            )
