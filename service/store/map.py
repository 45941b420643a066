"""The topological map's edges, and the robots."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from roomrec_core import world
from roomrec_core.tracking import EdgeTransform
from service.store import cursors
from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import decode_track, edge_record, edge_transform, pose
from service.store.errors import Conflict, Invalid, NotFound
from service.store.pages import (
    Page,
)
from service.store.records import (
    EdgeRecord,
    RobotRecord,
    RoomRecord,
)

ROBOTS = "robots"


class MapStore(StoreBase):
    """The map (active rooms and edges) and where each robot is."""

    def world_map(self) -> tuple[list[RoomRecord], list[EdgeRecord]]:
        """The active rooms (their records, not their models) and every edge, by id (plain
        rows, no ORM objects: the building page reads a thousand of each)."""
        with self._reading_core() as conn:
            rooms = conn.execute(_ROOMS.where(t.Room.merged_into.is_(None)).order_by(t.Room.id))
            edges = conn.execute(_EDGES.order_by(t.Edge.id))
            return (
                [RoomRecord(*row) for row in rooms],
                [
                    EdgeRecord(*row[:5], pose(*row[5:8]), row[8], row[9], row[10] or 0)
                    for row in edges
                ],
            )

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
            row = s.execute(_ROBOTS.where(t.Robot.robot_id == robot_id)).first()
            if row is None:
                raise NotFound(f"robot {robot_id!r} has not sent a scan yet")
            return _robot_record(row)

    def list_robots(self, limit: int, cursor: str | None = None) -> Page[RobotRecord]:
        """The robots by id, ``limit`` of them after the cursor; ``Invalid`` for a cursor this
        list did not give."""
        after = cursors.decode_str(ROBOTS, cursor)
        page = _ROBOTS if after is None else _ROBOTS.where(t.Robot.robot_id > after)
        with self.reading() as s:
            rows = s.execute(page.order_by(t.Robot.robot_id).limit(limit + 1)).all()
            count = s.scalar(select(func.count()).select_from(t.Robot)) or 0
        items = tuple(_robot_record(row) for row in rows[:limit])
        more = len(rows) > limit
        return Page(items, count, cursors.encode(ROBOTS, items[-1].robot_id) if more else None)


# a room's record (the fields of RoomRecord, in order), an edge's (EdgeRecord's, the
# transform in three columns)
_ROOMS = select(
    t.Room.id,
    t.Room.name,
    t.Room.n_points,
    t.Room.version,
    t.Room.origin_scan_id,
    t.Room.created_at,
    t.Room.updated_at,
    t.Room.merged_into,
)
_EDGES = select(
    t.Edge.id,
    t.Edge.a,
    t.Edge.b,
    t.Edge.kind,
    t.Edge.traversals,
    t.Edge.tx,
    t.Edge.ty,
    t.Edge.ttheta,
    t.Edge.sigma_m,
    t.Edge.sigma_rad,
    t.Edge.observations,
)

# a robot (not its last scan's cells) and the time its last scan was taken
_ROBOTS = select(
    t.Robot.robot_id,
    t.Robot.room_id,
    t.Robot.pose_x,
    t.Robot.pose_y,
    t.Robot.pose_theta,
    t.Robot.last_scan_id,
    t.Robot.updated_at,
    t.Robot.track,
    t.Scan.taken_at,
).outerjoin(t.Scan, t.Scan.id == t.Robot.last_scan_id)


def _robot_record(row: Any) -> RobotRecord:
    return RobotRecord(
        robot_id=row.robot_id,
        room_id=row.room_id,
        pose=pose(row.pose_x, row.pose_y, row.pose_theta),
        last_scan_id=row.last_scan_id,
        updated_at=row.updated_at,
        hypotheses=decode_track(row.track, None, None).hypotheses,
        last_taken_at=row.taken_at,
    )
