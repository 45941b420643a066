"""The statements of the per-scan path, built once per store.

Executing the same statement object again reuses its compiled form and result layout; a
new, even identical, statement is keyed and adapted again (about 0.1 ms each). Values go in
as execution parameters.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Connection, Dialect, bindparam, delete, insert, select, update

from service.store import tables as t
from service.store.codecs import model_columns, version_row
from service.store.errors import VersionConflict
from service.store.records import ModelChange, ModelKey, ModelUpdate
from service.store.upsert import Upsert


class ScanStatements:
    """The prebuilt statements of receiving a scan, the search context, the model reads and
    the outcome write."""

    def __init__(self, dialect: Dialect) -> None:
        self._reads()
        self._writes(dialect)

    def _reads(self) -> None:
        """The search context's, the models' and the annotations' reads."""
        room, ann, robot = t.Room, t.Annotation, t.Robot
        self.robot_room = select(robot.room_id).where(robot.robot_id == bindparam("robot_id"))
        self.robot_state = select(
            robot.room_id,
            robot.pose_x,
            robot.pose_y,
            robot.pose_theta,
            robot.pose_travel_m,
            robot.track,
            robot.last_cells,
            robot.last_taken_at,
        ).where(robot.robot_id == bindparam("robot_id"))
        self.active_keys = (
            select(room.id, room.version, room.origin_scan_id)
            .where(room.merged_into.is_(None))
            .order_by(room.id)
        )
        self.keys_of = self.active_keys.where(room.id.in_(bindparam("room_ids", expanding=True)))
        edge = t.Edge
        self.edges = select(
            edge.a, edge.b, edge.tx, edge.ty, edge.ttheta, edge.sigma_m, edge.sigma_rad
        )
        self.edge_of = select(
            edge.id, edge.tx, edge.ty, edge.ttheta, edge.observations, edge.disagreements
        ).where(edge.a == bindparam("a"), edge.b == bindparam("b"), edge.kind == bindparam("kind"))
        self.scan_features = select(t.Scan.id, t.Scan.feature_kind, t.Scan.features).where(
            t.Scan.id.in_(bindparam("scan_ids", expanding=True))
        )
        self.annotated = select(ann.room_id).distinct()
        self.merged_into = select(room.merged_into).where(room.id == bindparam("room_id"))
        self.models = select(
            room.id,
            room.version,
            room.origin_scan_id,
            room.points_xy,
            room.weights,
            room.last_seen_s,
            room.sightings,
            room.uses,
            room.cell_size_m,
            room.viewpoints_xy,
        ).where(room.id.in_(bindparam("room_ids", expanding=True)), room.merged_into.is_(None))
        self.annotations = (
            select(ann.id, ann.room_id, ann.kind, ann.label, ann.x, ann.y)
            .where(ann.room_id == bindparam("room_id"))
            .order_by(ann.id)
        )

    def _writes(self, dialect: Dialect) -> None:
        """Storing and discarding a scan, and the outcome's writes."""
        room, robot = t.Room, t.Robot
        self.insert_scan = insert(t.Scan)
        self.insert_image = insert(t.ScanImage)
        self.delete_scan = delete(t.Scan).where(t.Scan.id == bindparam("scan_id"))
        self.insert_room = insert(t.Room)
        self.insert_version = insert(t.RoomVersion)
        self.scan_outcome = update(t.Scan).where(t.Scan.id == bindparam("b_scan_id"))
        write_model = (
            update(room)
            .where(
                room.id == bindparam("b_room_id"),
                room.version == bindparam("b_version"),
                room.merged_into.is_(None),
            )
            .values(version=room.version + 1)
        )
        # the origin scan of the room written, to key the model written
        self.returning = bool(dialect.update_returning)
        self.write_model = (
            write_model.returning(room.origin_scan_id) if self.returning else write_model
        )
        self.origin_scan = select(room.origin_scan_id).where(room.id == bindparam("room_id"))
        robot_keys, seen = ["robot_id"], ["last_scan_id", "updated_at"]
        moved = [*seen, "room_id", "pose_x", "pose_y", "pose_theta", "pose_travel_m"]
        tracked = ["track", "last_cells", "last_taken_at"]
        self.robot_seen = Upsert(dialect.name, robot, robot_keys, seen)
        self.robot_moved = Upsert(dialect.name, robot, robot_keys, moved)
        self.robot_seen_tracked = Upsert(dialect.name, robot, robot_keys, [*seen, *tracked])
        self.robot_moved_tracked = Upsert(dialect.name, robot, robot_keys, [*moved, *tracked])
        self.robot_track = Upsert(dialect.name, robot, robot_keys, ["updated_at", *tracked])
        self.edge_insert = insert(t.Edge)
        self.edge_transform = update(t.Edge).where(t.Edge.id == bindparam("b_edge_id"))
        self.merge_states = update(t.Scan).where(
            t.Scan.id.in_(bindparam("b_scan_ids", expanding=True))
        )
        self.edge_crossed = Upsert(
            dialect.name,
            t.Edge,
            ["a", "b", "kind"],
            ["updated_at"],
            {"traversals": t.Edge.traversals + 1},
        )

    def write_model_at(
        self, conn: Connection, update_: ModelUpdate, *, now: datetime, change: ModelChange
    ) -> ModelKey:
        """The optimistic model write, recorded in the room's history as ``change``:
        ``VersionConflict`` (nothing written) when the room changed; the key of the state
        written."""
        params = {
            "b_room_id": update_.room_id,
            "b_version": update_.expected_version,
            "updated_at": now,
            **model_columns(update_.model),
        }
        res = conn.execute(self.write_model, params)
        if self.returning:
            row = res.first()
            if row is None:
                raise VersionConflict(f"room {update_.room_id} changed; retry")
            origin_scan_id = row[0]
        else:
            if res.rowcount != 1:
                raise VersionConflict(f"room {update_.room_id} changed; retry")
            origin_scan_id = conn.scalar(self.origin_scan, {"room_id": update_.room_id})
        version = update_.expected_version + 1
        conn.execute(
            self.insert_version, version_row(update_.room_id, version, update_.model, now, change)
        )
        return ModelKey(update_.room_id, version, origin_scan_id)
