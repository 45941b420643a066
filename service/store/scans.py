"""The per-scan fast path: receiving a scan, the search context, the models, the outcome.

It runs on SQLAlchemy Core connections with the prebuilt statements, not ORM sessions: a
few statements in few transactions, with the room models kept in the cache by version, so
an unchanged model is neither read nor decoded again. Writes that depend on what
recognition saw (model updates) are optimistic: they check the room's ``version`` and raise
``VersionConflict`` when another writer got there first; the caller re-runs recognition.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from datetime import datetime
from typing import Any

from sqlalchemy import Connection

from roomrec_core import Pose2, RoomModel, world
from roomrec_core.geometry import FloatArray
from roomrec_core.tracking import EdgeTransform
from service.store.base import StoreBase
from service.store.codecs import (
    decode_model,
    decode_track,
    edge_transform,
    inserted_id,
    model_columns,
    pack,
    pose,
    pose_columns,
    report_columns,
    track_columns,
    unpack,
    version_row,
)
from service.store.errors import Invalid
from service.store.records import (
    ModelChange,
    ModelKey,
    NewRoom,
    NewScan,
    RobotDeadReckoned,
    RobotFixed,
    ScanOutcome,
    SearchContext,
    TrackState,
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

    # ---- what recognition reads ------------------------------------------------------

    def search_context(self, robot_id: str) -> SearchContext:
        """The robot's current room, every active room (with its model's key), the map's
        connections and the rooms with annotations, in one read."""
        with self._reading_core() as conn:
            robot = conn.execute(self._sql.robot_state, {"robot_id": robot_id}).first()
            keys = tuple(ModelKey(*row) for row in conn.execute(self._sql.active_keys))
            edges = conn.execute(self._sql.edges).all()
            annotated = conn.scalars(self._sql.annotated).all()
        transforms = (edge_transform(*row) for row in edges)
        return SearchContext(
            robot_room_id=robot.room_id if robot is not None else None,
            room_ids=tuple(k.room_id for k in keys),
            edges=tuple((int(row[0]), int(row[1])) for row in edges),
            keys=keys,
            annotated_room_ids=frozenset(annotated),
            robot_pose=pose(robot.pose_x, robot.pose_y, robot.pose_theta) if robot else None,
            robot_travel_m=float(robot.pose_travel_m) if robot is not None else 0.0,
            track=(
                decode_track(robot.track, robot.last_cells, robot.last_taken_at)
                if robot is not None
                else TrackState()
            ),
            transforms=tuple(tf for tf in transforms if tf is not None),
        )

    def update_track(self, robot_id: str, track: TrackState) -> None:
        """Keep a robot's tracker state (a query scan: nothing else is stored)."""
        now = self.clock()
        with self._writing_core() as conn:
            self._sql.robot_seen_tracked(
                conn,
                {
                    "robot_id": robot_id,
                    "last_scan_id": None,
                    "updated_at": now,
                    **track_columns(track),
                },
            )

    def scan_features(self, scan_ids: Sequence[int]) -> dict[int, tuple[str, FloatArray]]:
        """The stored features ``(kind, array)`` of these scans (a robot's pending scans)."""
        if not scan_ids:
            return {}
        with self._reading_core() as conn:
            rows = conn.execute(self._sql.scan_features, {"scan_ids": list(scan_ids)}).all()
        return {
            int(i): (kind, unpack(data, 2 if kind == "points" else 6)) for i, kind, data in rows
        }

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
            model = decode_model(
                row[3], row[4], row[5], row[6], row[7], row[8], viewpoints_xy=row[9]
            )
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
        founded: int | None = None
        with self._writing_core() as conn:
            if isinstance(outcome.model, NewRoom):
                founded = self._insert_room(conn, outcome.scan_id, outcome.model, now)
                written = (ModelKey(founded, 1, outcome.scan_id), outcome.model.model)
                if outcome.track is not None:  # room -1 in the track is the room founded
                    outcome = replace(outcome, track=_founded(outcome.track, founded))
            elif outcome.model is not None:
                merged = ModelChange("scan", (*outcome.applied, outcome.scan_id))
                key = self._sql.write_model_at(conn, outcome.model, now=now, change=merged)
                written = (key, outcome.model.model)
            # a recognition that also founds a room (far out in its room) is stored as the
            # recognition; the robot goes on in the new room, at its origin
            scan_room = outcome.room_id if outcome.room_id is not None else founded
            conn.execute(self._sql.scan_outcome, _outcome_columns(outcome, scan_room, now))
            robot_room, robot_pose = scan_room, outcome.pose
            if founded is not None:
                robot_room, robot_pose = founded, Pose2(0.0, 0.0, 0.0)
            self._place_robot(conn, outcome, robot_room, robot_pose, now)
            if outcome.edge is not None and robot_room is not None:
                self._observe_edge(conn, outcome.edge, robot_room, now)
            for state, ids in (("applied", outcome.applied), ("discarded", outcome.discarded)):
                if ids:
                    conn.execute(
                        self._sql.merge_states, {"b_scan_ids": list(ids), "merge_state": state}
                    )
        if written is not None:  # committed: the model at this key is the stored one
            self.models.put(*written)
        return robot_room

    def _insert_room(self, conn: Connection, scan_id: int, room: NewRoom, now: datetime) -> int:
        row = {
            "version": 1,
            "origin_scan_id": scan_id,
            "created_at": now,
            "updated_at": now,
            **model_columns(room.model),
        }
        room_id = inserted_id(conn.execute(self._sql.insert_room, row))
        founded = ModelChange("founded", (scan_id,))
        conn.execute(self._sql.insert_version, version_row(room_id, 1, room.model, now, founded))
        return room_id

    def _place_robot(
        self,
        conn: Connection,
        outcome: ScanOutcome,
        room_id: int | None,
        at: Pose2 | None,
        now: datetime,
    ) -> None:
        """The robot and the edge it crossed: upserts, so concurrent first scans of one robot
        (or two robots crossing one door) cannot collide on PostgreSQL."""
        robot: dict[str, Any] = {
            "robot_id": outcome.robot_id,
            "last_scan_id": outcome.scan_id,
            "updated_at": now,
        }
        placed = outcome.robot
        if outcome.track is not None:
            robot.update(track_columns(outcome.track))
        tracked = outcome.track is not None
        moved = self._sql.robot_moved_tracked if tracked else self._sql.robot_moved
        seen = self._sql.robot_seen_tracked if tracked else self._sql.robot_seen
        if isinstance(placed, RobotFixed) and room_id is not None and at is not None:
            # the edge the pipeline decided, while the robot is still where it read it (a
            # merge or another scan of the robot may have moved it since)
            came_from = placed.came_from
            if came_from is not None and came_from == conn.scalar(
                self._sql.robot_room, {"robot_id": outcome.robot_id}
            ):
                a, b = world.normalize_edge(came_from, room_id)
                edge = {"a": a, "b": b, "kind": placed.edge_kind, "traversals": 1}
                self._sql.edge_crossed(conn, {**edge, "created_at": now, "updated_at": now})
            robot.update(room_id=room_id, pose_travel_m=0.0, **pose_columns(at))
            moved(conn, robot)
        elif isinstance(placed, RobotDeadReckoned):
            robot.update(
                room_id=placed.room_id, pose_travel_m=placed.travel_m, **pose_columns(placed.pose)
            )
            moved(conn, robot)
        else:
            seen(conn, robot)

    def _observe_edge(
        self, conn: Connection, edge: EdgeTransform, room_id: int, now: datetime
    ) -> None:
        """Record a measured transform between two rooms (``b == -1``: the room the outcome
        founded, ``room_id``). A first measurement is kept; a later one that agrees (within
        0.5 m and 5 degrees) refines it as a running mean; one that disagrees is counted,
        not averaged in."""
        a, b = edge.a, (room_id if edge.b == -1 else edge.b)
        if a == b:
            return
        a_from_b = edge.a_from_b
        if a > b:
            a, b, a_from_b = b, a, a_from_b.inverse()
        key = {"a": a, "b": b, "kind": "transition"}
        row = conn.execute(self._sql.edge_of, key).first()
        measured = {
            "tx": a_from_b.x,
            "ty": a_from_b.y,
            "ttheta": a_from_b.theta,
            "sigma_m": edge.sigma_m,
            "sigma_rad": edge.sigma_rad,
        }
        if row is None:
            conn.execute(
                self._sql.edge_insert,
                {
                    **key,
                    "traversals": 0,
                    "created_at": now,
                    "updated_at": now,
                    "observations": 1,
                    "disagreements": 0,
                    **measured,
                },
            )
            return
        edge_id, tx, ty, ttheta, n, disagreements = row
        old = pose(tx, ty, ttheta)
        values: dict[str, Any]
        if old is None:
            values = {**measured, "observations": 1}
        elif _agree(old, a_from_b):
            mean = _running_mean(old, a_from_b, n)
            values = {**pose_columns(mean, prefix="t"), "observations": n + 1}
        else:
            values = {"disagreements": (disagreements or 0) + 1}
        conn.execute(self._sql.edge_transform, {"b_edge_id": edge_id, "updated_at": now, **values})


def _founded(track: TrackState, room_id: int) -> TrackState:
    """The track with the room being founded (id -1) replaced by its id."""
    hyps = tuple(replace(h, room_id=room_id) if h.room_id == -1 else h for h in track.hypotheses)
    return replace(track, hypotheses=hyps)


def _agree(a: Pose2, b: Pose2, *, m: float = 0.5, rad: float = math.radians(5.0)) -> bool:
    dt, dr = a.distance_to(b)
    return dt <= m and dr <= rad


def _running_mean(old: Pose2, new: Pose2, n: int) -> Pose2:
    """The mean of ``n`` measurements ``old`` and one more, ``new`` (headings on the circle)."""
    w = n / (n + 1.0)
    theta = math.atan2(
        w * math.sin(old.theta) + (1 - w) * math.sin(new.theta),
        w * math.cos(old.theta) + (1 - w) * math.cos(new.theta),
    )
    return Pose2(w * old.x + (1 - w) * new.x, w * old.y + (1 - w) * new.y, theta)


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
        "merge_state": outcome.merge_state,
        **report_columns(outcome.report),
    }
