"""The per-scan fast path: receiving a scan, the search context, the models, the outcome.

It runs on SQLAlchemy Core connections with the prebuilt statements, not ORM sessions: a
few statements in few transactions, with the room models kept in the cache by version, so
an unchanged model is neither read nor decoded again. Writes that depend on what
recognition saw (model updates) are optimistic: they check the room's ``version`` and raise
``VersionConflict`` when another writer got there first; the caller re-runs recognition.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import Connection, select

from roomrec_core import RoomModel, world
from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import (
    decode_model,
    inserted_id,
    model_columns,
    pack,
    pose,
    pose_columns,
    scan_record,
)
from service.store.errors import Invalid, NotFound
from service.store.records import (
    ModelKey,
    NewRoom,
    NewScan,
    RobotDeadReckoned,
    RobotFixed,
    ScanOutcome,
    ScanRecord,
    SearchContext,
    VersionedModel,
)


class ScanStore(StoreBase):
    """Scans, and the reads and writes that processing one needs."""

    # ---- receiving and reading scans -------------------------------------------------

    def receive_scan(self, scan: NewScan) -> tuple[int, int | None]:
        """Check the room the hint names (when it names one) and store the scan, in one
        transaction: the scan's id and the active room the hint names (see
        :meth:`resolve_room_id`). ``Invalid``, with nothing stored, when that room does not
        exist."""
        with self._writing_core() as conn:
            hinted = scan.hint.room_id
            room_id = None if hinted is None else self._resolve(conn, hinted)
            row = {
                "robot_id": scan.robot_id,
                "taken_at": scan.taken_at,
                "received_at": self.clock(),
                "mode": scan.mode,
                "hint": scan.hint.text,
                "feature_kind": scan.feature_kind,
                "n_features": len(scan.features),
                "features": pack(scan.features),
            }
            scan_id = inserted_id(conn.execute(self._sql.insert_scan, row))
            if scan.images:
                conn.execute(
                    self._sql.insert_image,
                    [{"scan_id": scan_id, "part": p, "data": data} for p, data in scan.images],
                )
            return scan_id, room_id

    def discard_scan(self, scan_id: int) -> None:
        """Remove a scan that was refused after it was stored (no other row refers to it)."""
        with self._writing_core() as conn:
            conn.execute(self._sql.delete_scan, {"scan_id": scan_id})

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

    # ---- what recognition reads ------------------------------------------------------

    def search_context(self, robot_id: str) -> SearchContext:
        """The robot's current room, every active room (with its model's key), the map's
        connections and the rooms with annotations, in one read."""
        with self._reading_core() as conn:
            robot = conn.execute(self._sql.robot_state, {"robot_id": robot_id}).first()
            keys = tuple(ModelKey(*row) for row in conn.execute(self._sql.active_keys))
            edges = conn.execute(self._sql.edges).all()
            annotated = conn.scalars(self._sql.annotated).all()
        return SearchContext(
            robot_room_id=robot.room_id if robot is not None else None,
            room_ids=tuple(k.room_id for k in keys),
            edges=tuple((int(a), int(b)) for a, b in edges),
            keys=keys,
            annotated_room_ids=frozenset(annotated),
            robot_pose=pose(robot.pose_x, robot.pose_y, robot.pose_theta) if robot else None,
            robot_travel_m=float(robot.pose_travel_m) if robot is not None else 0.0,
        )

    def robot_room_id(self, robot_id: str) -> int | None:
        """The room the robot was last placed in (``None``: unknown robot, or no room)."""
        with self._reading_core() as conn:
            room_id: int | None = conn.scalar(self._sql.robot_room, {"robot_id": robot_id})
            return room_id

    def resolve_room_id(self, room_id: int) -> int:
        """The active room that ``room_id`` is (following merges); Invalid when unknown."""
        with self._reading_core() as conn:
            return self._resolve(conn, room_id)

    def _resolve(self, conn: Connection, room_id: int) -> int:
        seen: set[int] = set()
        current = room_id
        while True:
            row = conn.execute(self._sql.merged_into, {"room_id": current}).first()
            if row is None:
                raise Invalid(
                    f"room {room_id} does not exist; GET /v1/rooms lists the rooms, "
                    "or send hint null when the robot is lost"
                )
            merged_into = row[0]
            if merged_into is None or merged_into in seen:
                return current
            seen.add(current)
            current = merged_into

    # ---- the one way to read models --------------------------------------------------

    def models_at(self, keys: Sequence[ModelKey]) -> dict[int, VersionedModel]:
        """The models of the rooms ``keys`` name (from :meth:`search_context`).

        Models at those versions come from the cache; the others are read (one query) at
        their current version, which may be newer than the key's. Rooms merged or deleted
        since are left out. The answer is in the order of ``keys``.
        """
        found: dict[int, VersionedModel] = {}
        missing: list[int] = []
        for key in keys:
            model = self.models.get(key)
            if model is None:
                missing.append(key.room_id)
            else:
                found[key.room_id] = VersionedModel(key, model)
        if not missing:
            return found
        with self._reading_core() as conn:
            rows = conn.execute(self._sql.models, {"room_ids": missing}).all()
        for row in rows:
            key = ModelKey(row[0], row[1], row[2])
            model = decode_model(*row[3:])
            self.models.put(key, model)
            found[key.room_id] = VersionedModel(key, model)
        return {k.room_id: found[k.room_id] for k in keys if k.room_id in found}

    def models_of(self, room_ids: Sequence[int]) -> dict[int, VersionedModel]:
        """The current models of the active rooms among ``room_ids``, in room id order."""
        if not room_ids:
            return {}
        with self._reading_core() as conn:
            rows = conn.execute(self._sql.keys_of, {"room_ids": list(room_ids)}).all()
        return self.models_at([ModelKey(*row) for row in rows])

    def active_models(self) -> dict[int, VersionedModel]:
        """The current model of every active room, in room id order."""
        with self._reading_core() as conn:
            keys = [ModelKey(*row) for row in conn.execute(self._sql.active_keys)]
        return self.models_at(keys)

    # ---- the outcome -----------------------------------------------------------------

    def record_outcome(self, outcome: ScanOutcome) -> int | None:
        """Apply a processed scan in one transaction; the room it ended in.

        A model update is checked against the room's version and raises ``VersionConflict``
        when the room changed (nothing is written then); a new room is created with the
        scan as its origin. The robot is placed as ``outcome.robot`` says, and the map edge
        it crossed (if any) is strengthened.
        """
        now = self.clock()
        written: tuple[ModelKey, RoomModel] | None = None
        room_id = outcome.room_id
        with self._writing_core() as conn:
            if isinstance(outcome.model, NewRoom):
                room_id = self._insert_room(conn, outcome.scan_id, outcome.model, now)
                written = (ModelKey(room_id, 1, outcome.scan_id), outcome.model.model)
            elif outcome.model is not None:
                key = self._sql.write_model_at(conn, outcome.model, now=now)
                written = (key, outcome.model.model)
            conn.execute(self._sql.scan_outcome, _outcome_columns(outcome, room_id, now))
            self._place_robot(conn, outcome, room_id, now)
        if written is not None:  # committed: the model at this key is the stored one
            self.models.put(*written)
        return room_id

    def _insert_room(self, conn: Connection, scan_id: int, room: NewRoom, now: datetime) -> int:
        row = {
            "version": 1,
            "origin_scan_id": scan_id,
            "created_at": now,
            "updated_at": now,
            **model_columns(room.model),
        }
        return inserted_id(conn.execute(self._sql.insert_room, row))

    def _place_robot(
        self, conn: Connection, outcome: ScanOutcome, room_id: int | None, now: datetime
    ) -> None:
        """The robot and the edge it crossed: upserts, so concurrent first scans of one robot
        (or two robots crossing one door) cannot collide on PostgreSQL."""
        robot: dict[str, Any] = {
            "robot_id": outcome.robot_id,
            "last_scan_id": outcome.scan_id,
            "updated_at": now,
        }
        placed = outcome.robot
        if isinstance(placed, RobotFixed) and room_id is not None and outcome.pose is not None:
            # the edge the pipeline decided, while the robot is still where it read it (a
            # merge or another scan of the robot may have moved it since)
            came_from = placed.came_from
            if came_from is not None and came_from == conn.scalar(
                self._sql.robot_room, {"robot_id": outcome.robot_id}
            ):
                a, b = world.normalize_edge(came_from, room_id)
                edge = {"a": a, "b": b, "kind": placed.edge_kind, "traversals": 1}
                self._sql.edge_crossed(conn, {**edge, "created_at": now, "updated_at": now})
            robot.update(room_id=room_id, pose_travel_m=0.0, **pose_columns(outcome.pose))
            self._sql.robot_moved(conn, robot)
        elif isinstance(placed, RobotDeadReckoned):
            robot.update(
                room_id=placed.room_id, pose_travel_m=placed.travel_m, **pose_columns(placed.pose)
            )
            self._sql.robot_moved(conn, robot)
        else:
            self._sql.robot_seen(conn, robot)


def _outcome_columns(outcome: ScanOutcome, room_id: int | None, now: datetime) -> dict[str, Any]:
    """The parameters of the scan's outcome update."""
    match = outcome.match
    return {
        "b_scan_id": outcome.scan_id,
        "outcome": outcome.outcome,
        "searched": outcome.searched,
        "room_id": room_id,
        **pose_columns(outcome.pose),
        "matched_fraction": match.matched_fraction if match else None,
        "matched_points": match.matched_points if match else None,
        "data_points": match.data_points if match else None,
        "variance": match.variance if match else None,
        "processed_at": now,
    }
