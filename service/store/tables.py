"""ORM tables. The schema itself is created and changed only by ``migrations/``.

Arrays (model points, weights, scan features) are stored as little-endian float64 bytes:
decoding one is a ``numpy.frombuffer``, much faster than JSON.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    DateTime,
    Double,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


class UTCDateTime(TypeDecorator[datetime]):
    """A timezone-aware UTC timestamp on every backend (SQLite keeps no zone)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("timestamps must carry a time zone")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    pass


class Room(Base):
    __tablename__ = "rooms"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str | None] = mapped_column(String(200))
    version: Mapped[int] = mapped_column(Integer, default=1)
    origin_scan_id: Mapped[int | None] = mapped_column(Integer)
    merged_into: Mapped[int | None] = mapped_column(
        ForeignKey("rooms.id", ondelete="SET NULL"), index=True
    )
    n_points: Mapped[int] = mapped_column(Integer)
    uses: Mapped[int] = mapped_column(Integer, default=0)
    cell_size_m: Mapped[float] = mapped_column(Double)
    points_xy: Mapped[bytes] = mapped_column(LargeBinary)
    weights: Mapped[bytes] = mapped_column(LargeBinary)
    last_seen_s: Mapped[bytes] = mapped_column(LargeBinary)
    sightings: Mapped[bytes] = mapped_column(LargeBinary)
    # where the model's scans were taken (room frame); null: not known (stored before 0007)
    viewpoints_xy: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime)


class Scan(Base):
    __tablename__ = "scans"
    # the scans list's filters: one index led by each, newest (highest id) first within it,
    # holding the other filters' columns so that a combined filter is checked in the index
    __table_args__ = (
        Index("ix_scans_by_robot", "robot_id", "id", "outcome", "room_id", "taken_at"),
        Index("ix_scans_by_outcome", "outcome", "id", "robot_id", "room_id", "taken_at"),
        Index("ix_scans_by_room", "room_id", "id", "robot_id", "outcome", "taken_at"),
        Index("ix_scans_by_taken_at", "taken_at", "id", "robot_id", "outcome", "room_id"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    robot_id: Mapped[str] = mapped_column(String(200))
    taken_at: Mapped[datetime] = mapped_column(UTCDateTime)
    received_at: Mapped[datetime] = mapped_column(UTCDateTime)
    mode: Mapped[str] = mapped_column(String(20))
    hint: Mapped[str] = mapped_column(String(40))  # "absent", "null" or the room id
    feature_kind: Mapped[str] = mapped_column(String(10))  # "points" or "segments"
    n_features: Mapped[int] = mapped_column(Integer)
    features: Mapped[bytes] = mapped_column(LargeBinary)
    outcome: Mapped[str | None] = mapped_column(String(20))  # None until processed
    searched: Mapped[str | None] = mapped_column(String(10))
    room_id: Mapped[int | None] = mapped_column(ForeignKey("rooms.id", ondelete="SET NULL"))
    pose_x: Mapped[float | None] = mapped_column(Double)
    pose_y: Mapped[float | None] = mapped_column(Double)
    pose_theta: Mapped[float | None] = mapped_column(Double)
    matched_fraction: Mapped[float | None] = mapped_column(Double)
    matched_points: Mapped[int | None] = mapped_column(Integer)
    data_points: Mapped[int | None] = mapped_column(Integer)
    variance: Mapped[float | None] = mapped_column(Double)
    processed_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    # a scan whose recognition waits for the next scans: "pending", then "applied" (merged
    # into its room) or "discarded"; None for every other scan
    merge_state: Mapped[str | None] = mapped_column(String(12))
    # the decision's candidates (JSON), an ambiguous answer's discriminating places (float64
    # (K, 2), scan frame) and the processing time; null before migration 0006
    candidates: Mapped[str | None] = mapped_column(Text)
    discriminating: Mapped[bytes | None] = mapped_column(LargeBinary)
    latency_ms: Mapped[float | None] = mapped_column(Double)


class ScanImage(Base):
    __tablename__ = "scan_images"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="CASCADE"), index=True)
    part: Mapped[str] = mapped_column(String(200))
    data: Mapped[bytes] = mapped_column(LargeBinary)


class Robot(Base):
    __tablename__ = "robots"

    robot_id: Mapped[str] = mapped_column(String(200), primary_key=True)
    room_id: Mapped[int | None] = mapped_column(ForeignKey("rooms.id", ondelete="SET NULL"))
    pose_x: Mapped[float | None] = mapped_column(Double)
    pose_y: Mapped[float | None] = mapped_column(Double)
    pose_theta: Mapped[float | None] = mapped_column(Double)
    # odometry travel since the pose was last fixed by a recognition (0: just fixed)
    pose_travel_m: Mapped[float] = mapped_column(Double, default=0.0, server_default="0")
    last_scan_id: Mapped[int | None] = mapped_column(ForeignKey("scans.id", ondelete="SET NULL"))
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime)
    # the tracker's state (JSON: hypotheses and pending scans) and the last scan's cells
    track: Mapped[str | None] = mapped_column(Text)
    last_cells: Mapped[bytes | None] = mapped_column(LargeBinary)
    last_taken_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class Edge(Base):
    __tablename__ = "edges"
    __table_args__ = (UniqueConstraint("a", "b", "kind", name="uq_edges_a_b_kind"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    a: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    b: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(50))
    traversals: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime)
    # a_from_b, the transform mapping room b's frame into room a's; null until measured
    tx: Mapped[float | None] = mapped_column(Double)
    ty: Mapped[float | None] = mapped_column(Double)
    ttheta: Mapped[float | None] = mapped_column(Double)
    sigma_m: Mapped[float | None] = mapped_column(Double)
    sigma_rad: Mapped[float | None] = mapped_column(Double)
    observations: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    disagreements: Mapped[int] = mapped_column(Integer, default=0, server_default="0")


class Annotation(Base):
    __tablename__ = "annotations"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    room_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(50))
    label: Mapped[str] = mapped_column(String(200))
    x: Mapped[float] = mapped_column(Double)
    y: Mapped[float] = mapped_column(Double)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)


class Merge(Base):
    __tablename__ = "merges"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    survivor_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    absorbed_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    survivor_origin_scan_id: Mapped[int | None] = mapped_column(Integer)
    absorbed_origin_scan_id: Mapped[int | None] = mapped_column(Integer)
    tx: Mapped[float] = mapped_column(Double)
    ty: Mapped[float] = mapped_column(Double)
    ttheta: Mapped[float] = mapped_column(Double)
    at: Mapped[datetime] = mapped_column(UTCDateTime)


class LookAlike(Base):
    """A place room ``room_id``'s model fits that is not the same place (written by the merge
    job; ``share`` of the smaller model matched)."""

    __tablename__ = "look_alikes"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    room_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    other_room_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"))
    # other_from_room: maps this room's frame into the other room's where the two look alike
    tx: Mapped[float] = mapped_column(Double)
    ty: Mapped[float] = mapped_column(Double)
    ttheta: Mapped[float] = mapped_column(Double)
    share: Mapped[float] = mapped_column(Double)
    found_at: Mapped[datetime] = mapped_column(UTCDateTime)


class MergeCandidate(Base):
    """Two rooms a recognition found to be one place (``Decision.same_place``), for the next
    merge pass to try; ``room_from_other`` in ``tx, ty, ttheta``."""

    __tablename__ = "merge_candidates"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    room_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"), index=True)
    other_room_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"))
    tx: Mapped[float] = mapped_column(Double)
    ty: Mapped[float] = mapped_column(Double)
    ttheta: Mapped[float] = mapped_column(Double)
    found_at: Mapped[datetime] = mapped_column(UTCDateTime)


class RoomVersion(Base):
    """One version of a room's model, written with the change that made it: its size, its
    total weight and the cause (``service.store.records.ModelChange``)."""

    __tablename__ = "room_versions"
    __table_args__ = (Index("ix_room_versions_room_id_id", "room_id", "id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    room_id: Mapped[int] = mapped_column(ForeignKey("rooms.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    at: Mapped[datetime] = mapped_column(UTCDateTime)
    cause: Mapped[str] = mapped_column(String(20))
    n_points: Mapped[int] = mapped_column(Integer)
    total_weight: Mapped[float] = mapped_column(Double)
    scan_ids: Mapped[str] = mapped_column(Text)  # JSON list
    other_room_id: Mapped[int | None] = mapped_column(Integer)
    pruned_points: Mapped[int | None] = mapped_column(Integer)


class JobRun(Base):
    __tablename__ = "job_runs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job: Mapped[str] = mapped_column(String(50), index=True)
    holder: Mapped[str] = mapped_column(String(100))
    trigger: Mapped[str] = mapped_column(String(20))  # "schedule" or "admin"
    status: Mapped[str] = mapped_column(String(20))  # "ok", "failed", "refused"
    detail: Mapped[str] = mapped_column(Text)
    started_at: Mapped[datetime] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime] = mapped_column(UTCDateTime)


class JobLease(Base):
    __tablename__ = "job_leases"

    name: Mapped[str] = mapped_column(String(50), primary_key=True)
    holder: Mapped[str] = mapped_column(String(100))
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)


class ApiKey(Base):
    """An API key: only a salted hash of the secret is stored, and its first characters
    (``prefix``, not secret) to find it by."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    role: Mapped[str] = mapped_column(String(20))
    prefix: Mapped[str] = mapped_column(String(20), index=True)
    hash: Mapped[str] = mapped_column(String(300))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)
    last_used_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
