"""The only code that queries or commits: rooms, scans, robots, the map, merges and jobs.

Every public method is one transaction. Writes that depend on what recognition saw
(model updates) are optimistic: they check the room's ``version`` and raise
``VersionConflict`` when another writer got there first; the caller re-runs recognition.

The per-scan path (storing a scan, the search context, the models, the outcome) runs on
SQLAlchemy Core connections, not ORM sessions: a few statements in few transactions, with
the room models kept in a :class:`ModelCache` by version, so an unchanged model is neither
read nor decoded again.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any, NamedTuple

import numpy as np
from sqlalchemy import (
    Connection,
    CursorResult,
    Dialect,
    Engine,
    Executable,
    bindparam,
    delete,
    func,
    insert,
    or_,
    select,
    text,
    update,
)
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from roomrec_core import Pose2, RoomModel
from roomrec_core.geometry import FloatArray
from service import tables as t
from service.db import WRITE_OPTION

Clock = Callable[[], datetime]


def utc_now() -> datetime:
    return datetime.now(UTC)


class NotFound(LookupError):
    """An id that does not exist (answered 404)."""


class Invalid(ValueError):
    """A request that refers to something that cannot be used (answered 422)."""


class Conflict(RuntimeError):
    """A request that clashes with what is stored (answered 409)."""


class VersionConflict(RuntimeError):
    """A room changed between reading its model and writing the update: retry."""


def pack(arr: np.ndarray) -> bytes:
    """Array -> little-endian float64 bytes."""
    return np.ascontiguousarray(arr, dtype="<f8").tobytes()


def unpack(data: bytes, columns: int = 1) -> FloatArray:
    """Little-endian float64 bytes -> array of shape (N,) or (N, columns)."""
    arr = np.frombuffer(data, dtype="<f8").astype(np.float64)
    return arr if columns == 1 else arr.reshape(-1, columns)


@dataclass(frozen=True)
class RoomRecord:
    id: int
    name: str | None
    n_points: int
    version: int
    origin_scan_id: int | None
    created_at: datetime
    updated_at: datetime
    merged_into: int | None


@dataclass(frozen=True, eq=False)
class RoomState:
    """A room's record and its model, as read at ``record.version``."""

    record: RoomRecord
    model: RoomModel


@dataclass(frozen=True)
class AnnotationRecord:
    id: int
    room_id: int
    kind: str
    label: str
    x: float
    y: float


@dataclass(frozen=True)
class EdgeRecord:
    id: int
    a: int
    b: int
    kind: str
    traversals: int


@dataclass(frozen=True)
class RobotRecord:
    robot_id: str
    room_id: int | None
    pose: Pose2 | None
    last_scan_id: int | None
    updated_at: datetime


@dataclass(frozen=True)
class MatchRecord:
    matched_fraction: float
    matched_points: int
    data_points: int
    variance: float


@dataclass(frozen=True, eq=False)
class ScanRecord:
    id: int
    robot_id: str
    taken_at: datetime
    received_at: datetime
    mode: str
    hint: str
    feature_kind: str
    features: FloatArray
    outcome: str | None
    searched: str | None
    room_id: int | None
    pose: Pose2 | None
    match: MatchRecord | None
    processed_at: datetime | None


@dataclass(frozen=True)
class MergeRecord:
    survivor: int
    absorbed: int
    survivor_origin_scan_id: int | None
    absorbed_origin_scan_id: int | None
    transform: Pose2
    at: datetime


class ModelKey(NamedTuple):
    """Names one stored state of a room's model: every model write raises ``version``, and
    ``origin_scan_id`` tells a new room from a deleted one whose id the database reused."""

    room_id: int
    version: int
    origin_scan_id: int | None


@dataclass(frozen=True, eq=False)
class VersionedModel:
    """A room's model as stored at ``key.version``."""

    key: ModelKey
    model: RoomModel

    @property
    def version(self) -> int:
        return self.key.version


@dataclass(frozen=True)
class SearchContext:
    """What the recognition loop needs to pick the rooms to search, the model state
    (``keys``) of every active room and the rooms that have annotations, as read at once."""

    robot_room_id: int | None
    room_ids: tuple[int, ...]
    edges: tuple[tuple[int, int], ...]
    keys: tuple[ModelKey, ...] = ()
    annotated_room_ids: frozenset[int] = frozenset()
    robot_pose: Pose2 | None = None
    robot_travel_m: float = 0.0

    def keys_of(self, room_ids: Sequence[int]) -> list[ModelKey]:
        """The keys of those of ``room_ids`` that were active, in room id order."""
        wanted = set(room_ids)
        return [k for k in self.keys if k.room_id in wanted]


# Models kept decoded by the store: the hinted search reads a handful of rooms per scan;
# lost mode over more rooms than this reads the rest from the database, as without a cache.
MODEL_CACHE_ROOMS = 256


class ModelCache:
    """Decoded room models by :class:`ModelKey`, least recently used dropped first.

    A key names one immutable stored state (a write raises the version), so a hit is the
    model the database holds at that version; models are read-only arrays. Thread-safe.
    """

    def __init__(self, size: int = MODEL_CACHE_ROOMS) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._models: OrderedDict[ModelKey, RoomModel] = OrderedDict()

    def get(self, key: ModelKey) -> RoomModel | None:
        with self._lock:
            model = self._models.get(key)
            if model is not None:
                self._models.move_to_end(key)
            return model

    def put(self, key: ModelKey, model: RoomModel) -> None:
        with self._lock:
            self._models[key] = model
            self._models.move_to_end(key)
            while len(self._models) > self.size:
                self._models.popitem(last=False)

    def drop(self, room_ids: Sequence[int]) -> None:
        """Forget every state of these rooms (deleted rooms)."""
        gone = set(room_ids)
        with self._lock:
            for key in [k for k in self._models if k.room_id in gone]:
                del self._models[key]


@dataclass(frozen=True, eq=False)
class ModelUpdate:
    """Replace room ``room_id``'s model, provided it is still at ``expected_version``."""

    room_id: int
    expected_version: int
    model: RoomModel


def _inserted_id(res: CursorResult[Any]) -> int:
    key = res.inserted_primary_key
    assert key is not None
    return int(key[0])


def _pose(x: float | None, y: float | None, theta: float | None) -> Pose2 | None:
    if x is None or y is None or theta is None:
        return None
    return Pose2(x, y, theta)


def _room_record(row: t.Room) -> RoomRecord:
    return RoomRecord(
        id=row.id,
        name=row.name,
        n_points=row.n_points,
        version=row.version,
        origin_scan_id=row.origin_scan_id,
        created_at=row.created_at,
        updated_at=row.updated_at,
        merged_into=row.merged_into,
    )


def _room_model(row: t.Room) -> RoomModel:
    return _decode_model(
        row.points_xy, row.weights, row.last_seen_s, row.sightings, row.uses, row.cell_size_m
    )


def _decode_model(
    points_xy: bytes,
    weights: bytes,
    last_seen_s: bytes,
    sightings: bytes,
    uses: int,
    cell_size_m: float,
) -> RoomModel:
    return RoomModel(
        points_xy=unpack(points_xy, 2),
        weights=unpack(weights),
        last_seen_s=unpack(last_seen_s),
        sightings=unpack(sightings),
        uses=uses,
        cell_size_m=cell_size_m,
    )


def _model_columns(model: RoomModel) -> dict[str, Any]:
    return {
        "points_xy": pack(model.points_xy),
        "weights": pack(model.weights),
        "last_seen_s": pack(model.last_seen_s),
        "sightings": pack(model.sightings),
        "n_points": len(model),
        "uses": int(model.uses),
        "cell_size_m": float(model.cell_size_m),
    }


def _scan_record(row: t.Scan) -> ScanRecord:
    match = None
    if row.matched_fraction is not None:
        match = MatchRecord(
            matched_fraction=row.matched_fraction,
            matched_points=row.matched_points or 0,
            data_points=row.data_points or 0,
            variance=row.variance if row.variance is not None else 0.0,
        )
    return ScanRecord(
        id=row.id,
        robot_id=row.robot_id,
        taken_at=row.taken_at,
        received_at=row.received_at,
        mode=row.mode,
        hint=row.hint,
        feature_kind=row.feature_kind,
        features=unpack(row.features, 2 if row.feature_kind == "points" else 6),
        outcome=row.outcome,
        searched=row.searched,
        room_id=row.room_id,
        pose=_pose(row.pose_x, row.pose_y, row.pose_theta),
        match=match,
        processed_at=row.processed_at,
    )


def _annotation_record(row: t.Annotation) -> AnnotationRecord:
    return AnnotationRecord(row.id, row.room_id, row.kind, row.label, row.x, row.y)


def _edge_record(row: t.Edge) -> EdgeRecord:
    return EdgeRecord(row.id, row.a, row.b, row.kind, row.traversals)


class _Upsert:
    """INSERT a row or, when one with the same ``keys`` exists, set its ``columns`` to the new
    row's and apply ``extra`` (expressions of the existing row). One prebuilt statement on
    SQLite and PostgreSQL (so concurrent first inserts cannot collide there); an update and
    an insert on other databases."""

    def __init__(
        self,
        dialect: str,
        table: type[t.Base],
        keys: list[str],
        columns: list[str],
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.table, self.keys, self.columns, self.extra = table, keys, columns, extra or {}
        self.stmt: Executable | None = None
        if dialect == "postgresql":
            from sqlalchemy.dialects.postgresql import insert as pg_insert

            pg = pg_insert(table)
            self.stmt = pg.on_conflict_do_update(
                index_elements=keys, set_={**{c: pg.excluded[c] for c in columns}, **self.extra}
            )
        elif dialect == "sqlite":
            from sqlalchemy.dialects.sqlite import insert as sqlite_insert

            lite = sqlite_insert(table)
            self.stmt = lite.on_conflict_do_update(
                index_elements=keys, set_={**{c: lite.excluded[c] for c in columns}, **self.extra}
            )

    def __call__(self, conn: Connection, values: dict[str, Any]) -> None:
        if self.stmt is not None:
            conn.execute(self.stmt, values)
            return
        cols = self.table.__table__.c
        res = conn.execute(
            update(self.table)
            .where(*(cols[k] == values[k] for k in self.keys))
            .values(**{c: values[c] for c in self.columns}, **self.extra)
        )
        if res.rowcount == 0:
            conn.execute(insert(self.table).values(**values))


class _ScanStatements:
    """The statements of the per-scan path, built once per store.

    Executing the same statement object again reuses its compiled form and result layout;
    a new, even identical, statement is keyed and adapted again (about 0.1 ms each).
    Values go in as execution parameters.
    """

    def __init__(self, dialect: Dialect) -> None:
        room, ann = t.Room, t.Annotation
        self.robot_room = select(t.Robot.room_id).where(t.Robot.robot_id == bindparam("robot_id"))
        self.robot_state = select(
            t.Robot.room_id,
            t.Robot.pose_x,
            t.Robot.pose_y,
            t.Robot.pose_theta,
            t.Robot.pose_travel_m,
        ).where(t.Robot.robot_id == bindparam("robot_id"))
        self.active_keys = (
            select(room.id, room.version, room.origin_scan_id)
            .where(room.merged_into.is_(None))
            .order_by(room.id)
        )
        self.edges = select(t.Edge.a, t.Edge.b)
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
        ).where(room.id.in_(bindparam("room_ids", expanding=True)), room.merged_into.is_(None))
        self.annotations = (
            select(ann.id, ann.room_id, ann.kind, ann.label, ann.x, ann.y)
            .where(ann.room_id == bindparam("room_id"))
            .order_by(ann.id)
        )
        self.insert_scan = insert(t.Scan)
        self.insert_image = insert(t.ScanImage)
        self.delete_scan = delete(t.Scan).where(t.Scan.id == bindparam("scan_id"))
        self.insert_room = insert(t.Room)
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
        self.robot_seen = _Upsert(dialect.name, t.Robot, robot_keys, seen)
        self.robot_moved = _Upsert(
            dialect.name,
            t.Robot,
            robot_keys,
            [*seen, "room_id", "pose_x", "pose_y", "pose_theta", "pose_travel_m"],
        )
        self.edge_crossed = _Upsert(
            dialect.name,
            t.Edge,
            ["a", "b", "kind"],
            ["updated_at"],
            {"traversals": t.Edge.traversals + 1},
        )

    def write_model_at(self, conn: Connection, update_: ModelUpdate, *, now: datetime) -> ModelKey:
        """The optimistic model write: ``VersionConflict`` (nothing written) when the room
        changed; the key of the state written."""
        params = {
            "b_room_id": update_.room_id,
            "b_version": update_.expected_version,
            "updated_at": now,
            **_model_columns(update_.model),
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
        return ModelKey(update_.room_id, update_.expected_version + 1, origin_scan_id)


class Store:
    """Persistence of the world model over one SQLAlchemy engine.

    Parameters
    ----------
    engine : Engine
        A migrated database.
    clock : callable, optional
        Returns the current time (timezone-aware); the system clock by default.
    """

    def __init__(self, engine: Engine, *, clock: Clock = utc_now) -> None:
        self.engine = engine
        self.clock = clock
        self.models = ModelCache()
        self._write_engine = engine.execution_options(**{WRITE_OPTION: True})
        self._read = sessionmaker(engine, expire_on_commit=False)
        self._write = sessionmaker(self._write_engine, expire_on_commit=False)
        self._sql = _ScanStatements(engine.dialect)

    @contextmanager
    def reading(self) -> Iterator[Session]:
        with self._read() as session, session.begin():
            yield session

    @contextmanager
    def writing(self) -> Iterator[Session]:
        with self._write() as session, session.begin():
            yield session

    @contextmanager
    def _reading_core(self) -> Iterator[Connection]:
        """A read transaction on a Core connection (the per-scan path)."""
        with self.engine.begin() as conn:
            yield conn

    @contextmanager
    def _writing_core(self) -> Iterator[Connection]:
        """A write transaction on a Core connection (``BEGIN IMMEDIATE`` on SQLite)."""
        with self._write_engine.begin() as conn:
            yield conn

    # ---- health and statistics -------------------------------------------------------

    def ping(self) -> None:
        """Raise when the database does not answer."""
        with self.reading() as s:
            s.execute(text("SELECT 1"))

    def stats(self) -> dict[str, Any]:
        with self.reading() as s:
            rooms = s.scalar(select(func.count()).select_from(t.Room)) or 0
            active = (
                s.scalar(
                    select(func.count()).select_from(t.Room).where(t.Room.merged_into.is_(None))
                )
                or 0
            )
            points = (
                s.scalar(select(func.sum(t.Room.n_points)).where(t.Room.merged_into.is_(None))) or 0
            )
            outcomes = dict(
                s.execute(select(t.Scan.outcome, func.count()).group_by(t.Scan.outcome)).all()
            )
            last_runs = {}
            for job in ("merge-duplicates", "decay"):
                row = s.scalars(
                    select(t.JobRun).where(t.JobRun.job == job).order_by(t.JobRun.id.desc())
                ).first()
                if row is not None:
                    last_runs[job] = {
                        "status": row.status,
                        "finished_at": row.finished_at.isoformat(),
                        "detail": json.loads(row.detail),
                    }
            return {
                "rooms": active,
                "rooms_merged": rooms - active,
                "model_points": int(points),
                "scans": sum(outcomes.values()),
                "scans_by_outcome": {
                    (k if k is not None else "pending"): v
                    for k, v in sorted(outcomes.items(), key=lambda kv: str(kv[0]))
                },
                "robots": s.scalar(select(func.count()).select_from(t.Robot)) or 0,
                "edges": s.scalar(select(func.count()).select_from(t.Edge)) or 0,
                "annotations": s.scalar(select(func.count()).select_from(t.Annotation)) or 0,
                "merges": s.scalar(select(func.count()).select_from(t.Merge)) or 0,
                "last_job_runs": last_runs,
            }

    def count_active_rooms(self) -> int:
        with self.reading() as s:
            return (
                s.scalar(
                    select(func.count()).select_from(t.Room).where(t.Room.merged_into.is_(None))
                )
                or 0
            )

    # ---- scans ---------------------------------------------------------------------

    def receive_scan(
        self,
        *,
        hint_room_id: int | None,
        robot_id: str,
        taken_at: datetime,
        mode: str,
        hint: str,
        feature_kind: str,
        features: np.ndarray,
        images: Sequence[tuple[str, bytes]] = (),
    ) -> tuple[int, int | None]:
        """Check the hinted room (when given) and store the scan, in one transaction: the
        scan's id and the active room the hint names (see :meth:`resolve_room_id`).
        ``Invalid``, with nothing stored, when that room does not exist."""
        with self._writing_core() as conn:
            room_id = None if hint_room_id is None else self._resolve(conn, hint_room_id)
            scan_id = self._insert_scan(
                conn, robot_id, taken_at, mode, hint, feature_kind, features, images
            )
            return scan_id, room_id

    def _insert_scan(
        self,
        conn: Connection,
        robot_id: str,
        taken_at: datetime,
        mode: str,
        hint: str,
        feature_kind: str,
        features: np.ndarray,
        images: Sequence[tuple[str, bytes]],
    ) -> int:
        row = {
            "robot_id": robot_id,
            "taken_at": taken_at,
            "received_at": self.clock(),
            "mode": mode,
            "hint": hint,
            "feature_kind": feature_kind,
            "n_features": len(features),
            "features": pack(features),
        }
        scan_id = _inserted_id(conn.execute(self._sql.insert_scan, row))
        if images:
            conn.execute(
                self._sql.insert_image,
                [{"scan_id": scan_id, "part": part, "data": data} for part, data in images],
            )
        return scan_id

    def discard_scan(self, scan_id: int) -> None:
        """Remove a scan that was refused after it was stored (no other row refers to it)."""
        with self._writing_core() as conn:
            conn.execute(self._sql.delete_scan, {"scan_id": scan_id})

    def get_scan(self, scan_id: int) -> ScanRecord:
        with self.reading() as s:
            row = s.get(t.Scan, scan_id)
            if row is None:
                raise NotFound(f"scan {scan_id} does not exist")
            return _scan_record(row)

    def recent_scans(self, limit: int = 20) -> list[ScanRecord]:
        with self.reading() as s:
            rows = s.scalars(select(t.Scan).order_by(t.Scan.id.desc()).limit(limit)).all()
            return [_scan_record(r) for r in rows]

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
            robot_pose=_pose(robot.pose_x, robot.pose_y, robot.pose_theta) if robot else None,
            robot_travel_m=float(robot.pose_travel_m) if robot is not None else 0.0,
        )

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

    def load_models(self, room_ids: Sequence[int]) -> dict[int, RoomState]:
        """The active rooms among ``room_ids`` with their models (one consistent read)."""
        if not room_ids:
            return {}
        with self.reading() as s:
            rows = s.scalars(
                select(t.Room).where(t.Room.id.in_(list(room_ids)), t.Room.merged_into.is_(None))
            ).all()
            return {r.id: RoomState(_room_record(r), _room_model(r)) for r in rows}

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
            model = _decode_model(*row[3:])
            self.models.put(key, model)
            found[key.room_id] = VersionedModel(key, model)
        return {k.room_id: found[k.room_id] for k in keys if k.room_id in found}

    def record_outcome(
        self,
        *,
        scan_id: int,
        robot_id: str,
        outcome: str,
        searched: str | None,
        room_id: int | None,
        pose: Pose2 | None,
        match: MatchRecord | None,
        model_update: ModelUpdate | None = None,
        new_room: RoomModel | None = None,
        move_robot: bool = False,
        edge_kind: str = "transition",
        dead_reckoned: tuple[int, Pose2, float] | None = None,
    ) -> int | None:
        """Apply a processed scan in one transaction; the room it ended in.

        The model update (when given) is checked against the room's version and raises
        ``VersionConflict`` when the room changed (nothing is written then). A new room
        (``new_room``) is created with the scan as its origin. When ``move_robot``, the
        robot moves to the room and a change of room becomes (or strengthens) a map edge;
        its pose is then fixed (odometry travel 0). ``dead_reckoned`` ``(room, pose,
        travel_m)`` instead sets the pose the robot's odometry predicts in its room.
        """
        from roomrec_core import world

        now = self.clock()
        sql = self._sql
        written: tuple[ModelKey, RoomModel] | None = None
        with self._writing_core() as conn:
            if model_update is not None:
                written = (sql.write_model_at(conn, model_update, now=now), model_update.model)
            if new_room is not None:
                room = {
                    "version": 1,
                    "origin_scan_id": scan_id,
                    "created_at": now,
                    "updated_at": now,
                    **_model_columns(new_room),
                }
                room_id = _inserted_id(conn.execute(sql.insert_room, room))
                written = (ModelKey(room_id, 1, scan_id), new_room)
            conn.execute(
                sql.scan_outcome,
                {
                    "b_scan_id": scan_id,
                    "outcome": outcome,
                    "searched": searched,
                    "room_id": room_id,
                    "pose_x": pose.x if pose else None,
                    "pose_y": pose.y if pose else None,
                    "pose_theta": pose.theta if pose else None,
                    "matched_fraction": match.matched_fraction if match else None,
                    "matched_points": match.matched_points if match else None,
                    "data_points": match.data_points if match else None,
                    "variance": match.variance if match else None,
                    "processed_at": now,
                },
            )
            # The robot and the edge it crossed: upserts, so concurrent first scans of one
            # robot (or two robots crossing one door) cannot collide on PostgreSQL.
            robot: dict[str, Any] = {
                "robot_id": robot_id,
                "last_scan_id": scan_id,
                "updated_at": now,
            }
            if move_robot and room_id is not None and pose is not None:
                previous_room = conn.scalar(sql.robot_room, {"robot_id": robot_id})
                edge = world.transition_edge(previous_room, room_id)
                if edge is not None:
                    sql.edge_crossed(
                        conn,
                        {
                            "a": edge[0],
                            "b": edge[1],
                            "kind": edge_kind,
                            "traversals": 1,
                            "created_at": now,
                            "updated_at": now,
                        },
                    )
                robot.update(
                    room_id=room_id,
                    pose_x=pose.x,
                    pose_y=pose.y,
                    pose_theta=pose.theta,
                    pose_travel_m=0.0,
                )
                sql.robot_moved(conn, robot)
            elif dead_reckoned is not None:
                at_room, at, travel_m = dead_reckoned
                robot.update(
                    room_id=at_room,
                    pose_x=at.x,
                    pose_y=at.y,
                    pose_theta=at.theta,
                    pose_travel_m=travel_m,
                )
                sql.robot_moved(conn, robot)
            else:
                sql.robot_seen(conn, robot)
        if written is not None:  # committed: the model at this key is the stored one
            self.models.put(*written)
        return room_id

    # ---- rooms ---------------------------------------------------------------------

    def list_rooms(self, *, include_merged: bool = False) -> list[RoomRecord]:
        with self.reading() as s:
            q = select(t.Room).order_by(t.Room.id)
            if not include_merged:
                q = q.where(t.Room.merged_into.is_(None))
            return [_room_record(r) for r in s.scalars(q).all()]

    def get_room(self, room_id: int) -> RoomState:
        with self.reading() as s:
            row = s.get(t.Room, room_id)
            if row is None:
                raise NotFound(f"room {room_id} does not exist; GET /v1/rooms lists the rooms")
            return RoomState(_room_record(row), _room_model(row))

    def rename_room(self, room_id: int, name: str | None) -> RoomRecord:
        with self.writing() as s:
            row = s.get(t.Room, room_id)
            if row is None:
                raise NotFound(f"room {room_id} does not exist; GET /v1/rooms lists the rooms")
            row.name = name
            row.updated_at = self.clock()
            s.flush()
            return _room_record(row)

    def delete_room(self, room_id: int) -> None:
        """Delete a room and the rooms merged into it (they are the same place)."""
        with self.writing() as s:
            row = s.get(t.Room, room_id)
            if row is None:
                raise NotFound(f"room {room_id} does not exist; GET /v1/rooms lists the rooms")
            absorbed = s.scalars(select(t.Room.id).where(t.Room.merged_into == room_id)).all()
            s.execute(delete(t.Room).where(t.Room.merged_into == room_id))
            s.delete(row)
        self.models.drop([room_id, *absorbed])

    def annotations(self, room_id: int) -> list[AnnotationRecord]:
        with self._reading_core() as conn:
            rows = conn.execute(self._sql.annotations, {"room_id": room_id}).all()
        return [AnnotationRecord(*row) for row in rows]

    def add_annotation(
        self, room_id: int, *, kind: str, label: str, x: float, y: float
    ) -> AnnotationRecord:
        with self.writing() as s:
            room = s.get(t.Room, room_id)
            if room is None:
                raise NotFound(f"room {room_id} does not exist; GET /v1/rooms lists the rooms")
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
            return _annotation_record(row)

    def delete_annotation(self, room_id: int, annotation_id: int) -> None:
        with self.writing() as s:
            row = s.get(t.Annotation, annotation_id)
            if row is None or row.room_id != room_id:
                raise NotFound(f"room {room_id} has no annotation {annotation_id}")
            s.delete(row)

    # ---- map and robots --------------------------------------------------------------

    def world_map(self) -> tuple[list[RoomRecord], list[EdgeRecord]]:
        with self.reading() as s:
            rooms = s.scalars(
                select(t.Room).where(t.Room.merged_into.is_(None)).order_by(t.Room.id)
            ).all()
            edges = s.scalars(select(t.Edge).order_by(t.Edge.id)).all()
            return [_room_record(r) for r in rooms], [_edge_record(e) for e in edges]

    def add_edge(self, a: int, b: int, kind: str) -> EdgeRecord:
        if a == b:
            raise Invalid(f"an edge needs two different rooms, got a = b = {a}")
        lo, hi = min(a, b), max(a, b)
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
                return _edge_record(row)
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
                pose=_pose(row.pose_x, row.pose_y, row.pose_theta),
                last_scan_id=row.last_scan_id,
                updated_at=row.updated_at,
            )

    # ---- merges, maintenance and jobs -----------------------------------------------

    def merges(self) -> list[MergeRecord]:
        with self.reading() as s:
            rows = s.scalars(select(t.Merge).order_by(t.Merge.id)).all()
            return [
                MergeRecord(
                    survivor=r.survivor_id,
                    absorbed=r.absorbed_id,
                    survivor_origin_scan_id=r.survivor_origin_scan_id,
                    absorbed_origin_scan_id=r.absorbed_origin_scan_id,
                    transform=Pose2(r.tx, r.ty, r.ttheta),
                    at=r.at,
                )
                for r in rows
            ]

    def active_models(self) -> dict[int, RoomState]:
        with self.reading() as s:
            rows = s.scalars(
                select(t.Room).where(t.Room.merged_into.is_(None)).order_by(t.Room.id)
            ).all()
            return {r.id: RoomState(_room_record(r), _room_model(r)) for r in rows}

    def replace_model(self, update_: ModelUpdate) -> None:
        """Write a maintained model (decay, pruning); ``VersionConflict`` when it changed."""
        with self._writing_core() as conn:
            key = self._sql.write_model_at(conn, update_, now=self.clock())
        self.models.put(key, update_.model)

    def apply_merge(
        self,
        *,
        survivor: RoomState,
        absorbed: RoomState,
        survivor_from_absorbed: Pose2,
        merged: RoomModel,
    ) -> None:
        """Absorb one room into another in one transaction.

        The survivor gets the merged model; the absorbed room keeps its rows with
        ``merged_into`` set; scans, robots, annotations and edges move to the survivor
        with their coordinates brought into the survivor's frame; the merge is recorded.
        Raises ``VersionConflict`` when either room changed since it was read.
        """
        sid, aid = survivor.record.id, absorbed.record.id
        tf = survivor_from_absorbed
        now = self.clock()
        with self.writing() as s:
            for state, values in (
                (survivor, _model_columns(merged)),
                (absorbed, {"merged_into": sid}),
            ):
                res = s.execute(
                    update(t.Room)
                    .where(
                        t.Room.id == state.record.id,
                        t.Room.version == state.record.version,
                        t.Room.merged_into.is_(None),
                    )
                    .values(version=t.Room.version + 1, updated_at=now, **values)
                    .execution_options(synchronize_session=False)
                )
                if res.rowcount != 1:  # type: ignore[attr-defined]
                    raise VersionConflict(f"room {state.record.id} changed; retry the merge")
            s.execute(
                update(t.Room)
                .where(t.Room.merged_into == aid)
                .values(merged_into=sid)
                .execution_options(synchronize_session=False)
            )
            for scan in s.scalars(select(t.Scan).where(t.Scan.room_id == aid)):
                scan.room_id = sid
                pose = _pose(scan.pose_x, scan.pose_y, scan.pose_theta)
                if pose is not None:
                    p = tf.compose(pose)
                    scan.pose_x, scan.pose_y, scan.pose_theta = p.x, p.y, p.theta
            for robot in s.scalars(select(t.Robot).where(t.Robot.room_id == aid)):
                robot.room_id = sid
                pose = _pose(robot.pose_x, robot.pose_y, robot.pose_theta)
                if pose is not None:
                    p = tf.compose(pose)
                    robot.pose_x, robot.pose_y, robot.pose_theta = p.x, p.y, p.theta
                robot.updated_at = now
            for ann in s.scalars(select(t.Annotation).where(t.Annotation.room_id == aid)):
                x, y = tf.apply([[ann.x, ann.y]])[0]
                ann.room_id, ann.x, ann.y = sid, float(x), float(y)
            for edge in list(
                s.scalars(select(t.Edge).where(or_(t.Edge.a == aid, t.Edge.b == aid)))
            ):
                a = sid if edge.a == aid else edge.a
                b = sid if edge.b == aid else edge.b
                s.delete(edge)
                s.flush()
                if a != b:
                    lo, hi = min(a, b), max(a, b)
                    other = s.scalars(
                        select(t.Edge).where(
                            t.Edge.a == lo, t.Edge.b == hi, t.Edge.kind == edge.kind
                        )
                    ).first()
                    if other is not None:
                        other.traversals += edge.traversals
                        other.updated_at = now
                    else:
                        s.add(
                            t.Edge(
                                a=lo,
                                b=hi,
                                kind=edge.kind,
                                traversals=edge.traversals,
                                created_at=edge.created_at,
                                updated_at=now,
                            )
                        )
                    s.flush()
            s.add(
                t.Merge(
                    survivor_id=sid,
                    absorbed_id=aid,
                    survivor_origin_scan_id=survivor.record.origin_scan_id,
                    absorbed_origin_scan_id=absorbed.record.origin_scan_id,
                    tx=tf.x,
                    ty=tf.y,
                    ttheta=tf.theta,
                    at=now,
                )
            )

    def try_lease(self, name: str, holder: str, *, ttl_s: float) -> bool:
        """Take job ``name``'s lease for ``ttl_s`` unless another holder has a live one."""
        now = self.clock()
        expires = now + timedelta(seconds=ttl_s)
        try:
            with self.writing() as s:
                res = s.execute(
                    update(t.JobLease)
                    .where(
                        t.JobLease.name == name,
                        or_(t.JobLease.expires_at < now, t.JobLease.holder == holder),
                    )
                    .values(holder=holder, expires_at=expires)
                    .execution_options(synchronize_session=False)
                )
                if res.rowcount == 1:  # type: ignore[attr-defined]
                    return True
                if s.get(t.JobLease, name) is not None:
                    return False
                s.execute(insert(t.JobLease).values(name=name, holder=holder, expires_at=expires))
                return True
        except IntegrityError:
            return False

    def release_lease(self, name: str, holder: str) -> None:
        with self.writing() as s:
            s.execute(
                delete(t.JobLease).where(t.JobLease.name == name, t.JobLease.holder == holder)
            )

    def record_job_run(
        self,
        *,
        job: str,
        holder: str,
        trigger: str,
        status: str,
        detail: dict[str, Any],
        started_at: datetime,
    ) -> None:
        with self.writing() as s:
            s.add(
                t.JobRun(
                    job=job,
                    holder=holder,
                    trigger=trigger,
                    status=status,
                    detail=json.dumps(detail, sort_keys=True, default=str),
                    started_at=started_at,
                    finished_at=self.clock(),
                )
            )
