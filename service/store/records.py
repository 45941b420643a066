"""What the store hands out and takes in: frozen records, never ORM rows or sessions."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import NamedTuple

from roomrec_core import Pose2, RoomModel
from roomrec_core.geometry import FloatArray
from roomrec_core.tracking import EdgeTransform, Hypothesis
from service.domain import FeatureKind, Hint, Mode, Role

Clock = Callable[[], datetime]


def utc_now() -> datetime:
    return datetime.now(UTC)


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


class ModelKey(NamedTuple):
    """Names one stored state of a room's model: every model write raises ``version``, and
    ``origin_scan_id`` tells a new room from a deleted one whose id the database reused."""

    room_id: int
    version: int
    origin_scan_id: int | None


@dataclass(frozen=True, eq=False)
class VersionedModel:
    """A room's model as stored at ``key.version``: what every model read returns."""

    key: ModelKey
    model: RoomModel

    @property
    def room_id(self) -> int:
        return self.key.room_id

    @property
    def version(self) -> int:
        return self.key.version


@dataclass(frozen=True, eq=False)
class RoomState(VersionedModel):
    """A room's model with the room's record, as read at ``record.version`` (one room)."""

    record: RoomRecord

    @classmethod
    def of(cls, record: RoomRecord, model: RoomModel) -> RoomState:
        return cls(ModelKey(record.id, record.version, record.origin_scan_id), model, record)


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
    """A map edge; ``a_from_b`` (when measured) maps room ``b``'s frame into room ``a``'s."""

    id: int
    a: int
    b: int
    kind: str
    traversals: int
    a_from_b: Pose2 | None = None
    sigma_m: float | None = None
    sigma_rad: float | None = None
    observations: int = 0


@dataclass(frozen=True)
class RobotRecord:
    robot_id: str
    room_id: int | None
    pose: Pose2 | None
    last_scan_id: int | None
    updated_at: datetime
    hypotheses: tuple[Hypothesis, ...] = ()
    last_taken_at: datetime | None = None  # the taken_at of its last stored scan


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
    mode: Mode
    hint: Hint
    feature_kind: str
    features: FloatArray
    outcome: str | None
    searched: str | None
    room_id: int | None
    pose: Pose2 | None
    match: MatchRecord | None
    processed_at: datetime | None
    merge_state: str | None = None
    report: ScanReport | None = None  # None: stored before migration 0006, or processing


@dataclass(frozen=True)
class CandidateRecord:
    """One candidate of a scan's decision: the room, the scan's pose in it (room frame), the
    share of the scan matched there and the fit's variance (m^2; ``None`` when unknown, e.g.
    a tracker's hypothesis)."""

    room_id: int
    pose: Pose2
    matched_fraction: float
    variance: float | None = None


@dataclass(frozen=True, eq=False)
class ScanReport:
    """What a processed scan's decision was, kept for the dashboard: every candidate (best
    first), the discriminating places of an ambiguous answer ((K, 2), scan frame) and the
    processing time, ms."""

    candidates: tuple[CandidateRecord, ...]
    discriminating: FloatArray
    latency_ms: float


@dataclass(frozen=True)
class ModelChange:
    """Why a room's model changed, recorded with its new version: ``founded`` (by
    ``scan_ids[0]``), ``scan`` (these scans merged into it), ``merge`` (room
    ``other_room_id`` absorbed), ``merged_into`` (absorbed by ``other_room_id``) or
    ``decay`` (``pruned_points`` points pruned)."""

    cause: str
    scan_ids: tuple[int, ...] = ()
    other_room_id: int | None = None
    pruned_points: int | None = None


@dataclass(frozen=True, eq=False)
class NewScan:
    """A scan as received, to store before it is processed. ``features`` is (N, 2) points or
    (N, 6) segments, scan frame; ``images`` are ``(part name, bytes)``."""

    robot_id: str
    taken_at: datetime
    mode: Mode
    hint: Hint
    feature_kind: FeatureKind
    features: FloatArray
    images: tuple[tuple[str, bytes], ...] = ()


@dataclass(frozen=True)
class KeyRecord:
    """An API key as listed: never its secret nor its hash."""

    id: int
    name: str
    role: Role
    prefix: str
    created_at: datetime
    last_used_at: datetime | None
    revoked_at: datetime | None


@dataclass(frozen=True)
class MergeRecord:
    survivor: int
    absorbed: int
    survivor_origin_scan_id: int | None
    absorbed_origin_scan_id: int | None
    transform: Pose2
    at: datetime


@dataclass(frozen=True)
class PendingScan:
    """A robot's scan that waits for its hypothesis (``lineage``) to be confirmed: then it is
    merged into ``room_id`` at ``pose``."""

    scan_id: int
    lineage: int
    room_id: int
    pose: Pose2


@dataclass(frozen=True, eq=False)
class TrackState:
    """What the tracker keeps per robot between scans."""

    hypotheses: tuple[Hypothesis, ...] = ()
    pending: tuple[PendingScan, ...] = ()
    last_cells: FloatArray | None = None
    last_taken_at: datetime | None = None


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
    track: TrackState = TrackState()
    transforms: tuple[EdgeTransform, ...] = ()

    def keys_of(self, room_ids: Sequence[int]) -> list[ModelKey]:
        """The keys of those of ``room_ids`` that were active, in room id order."""
        wanted = set(room_ids)
        return [k for k in self.keys if k.room_id in wanted]


# ---- one processed scan: what it changes ------------------------------------------------


@dataclass(frozen=True, eq=False)
class ModelUpdate:
    """Replace room ``room_id``'s model, provided it is still at ``expected_version``."""

    room_id: int
    expected_version: int
    model: RoomModel


@dataclass(frozen=True, eq=False)
class NewRoom:
    """Found a room with this model; the scan is its origin (its frame, the room frame)."""

    model: RoomModel


@dataclass(frozen=True)
class RobotFixed:
    """The robot is where the outcome says (its room and pose; odometry travel back to 0).

    ``came_from`` is the room it left to get there, when it changed rooms (the pipeline
    decides, ``roomrec_core.world.transition_edge``): that map edge is strengthened.
    """

    came_from: int | None = None
    edge_kind: str = "transition"


@dataclass(frozen=True)
class RobotDeadReckoned:
    """The robot stays unrecognized, at the pose its odometry predicts in room ``room_id``
    after ``travel_m`` metres since its pose was last fixed."""

    room_id: int
    pose: Pose2
    travel_m: float


@dataclass(frozen=True, eq=False)
class ScanOutcome:
    """One processed scan, applied by ``Store.record_outcome`` in one transaction.

    ``room_id``, ``pose`` and ``match`` are what the scan is stored with (``room_id`` is the
    new room's for a :class:`NewRoom`); ``model`` is what changes in the world model;
    ``robot`` what happens to the robot (``None``: it was only seen); ``track`` the robot's
    tracker state after the scan; ``edge`` a transform the scan measured between two rooms
    (``b == -1``: the room this outcome founds); ``merge_state`` the scan's own ("pending"
    when it waits for confirmation); ``applied`` and ``discarded`` the robot's pending
    scans this outcome merged (into ``model``) or dropped; ``report`` what the dashboard
    keeps of the decision (its candidates, discriminating places, latency).
    """

    scan_id: int
    robot_id: str
    outcome: str
    searched: str | None
    room_id: int | None = None
    pose: Pose2 | None = None
    match: MatchRecord | None = None
    model: ModelUpdate | NewRoom | None = None
    robot: RobotFixed | RobotDeadReckoned | None = None
    track: TrackState | None = None
    edge: EdgeTransform | None = None
    merge_state: str | None = None
    applied: tuple[int, ...] = ()
    discarded: tuple[int, ...] = ()
    report: ScanReport | None = None
