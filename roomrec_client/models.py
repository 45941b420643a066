"""The request and response bodies of the roomrec HTTP API, as the client sees them.

One class per schema of ``openapi.json`` (``components/schemas``), named alike; the fields
are the schema's, with the same optionality (``tests/client`` checks it). The answers keep
fields a newer daemon adds (``extra="allow"``) so that an older client still reads them.
Units are metres and radians; frames follow REP-103 (see ``docs/api.md``).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class _Model(BaseModel):
    model_config = ConfigDict(extra="allow")


class ErrorOut(_Model):
    detail: str


class Pose(_Model):
    """The scan frame in the room frame: ``p_room = R(theta) @ p_scan + [x, y]``."""

    x: float
    y: float
    theta: float


# ---- requests ----------------------------------------------------------------------------


class RoomHint(_Model):
    room_id: int


class OdometryIn(_Model):
    """This scan's frame in the previous scan's frame (the robot's motion since then)."""

    x: float
    y: float
    theta: float


class ScanIn(_Model):
    robot_id: str
    taken_at: datetime | None = None
    mode: str = "localize"
    hint: RoomHint | None = None
    odometry: OdometryIn | None = None
    points: list[list[float]] | None = None
    segments: list[list[float]] | None = None


class CameraIn(_Model):
    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    height_m: float


class StereoViewIn(_Model):
    heading_deg: float
    left: str
    right: str


class StereoMeta(_Model):
    robot_id: str
    taken_at: datetime | None = None
    mode: str = "localize"
    hint: RoomHint | None = None
    odometry: OdometryIn | None = None
    camera: CameraIn
    views: list[StereoViewIn]


class RoomPatch(_Model):
    name: str | None


class AnnotationIn(_Model):
    kind: str
    label: str = ""
    x: float
    y: float


class EdgeIn(_Model):
    a: int
    b: int
    kind: str = "door"


# ---- scans -------------------------------------------------------------------------------


class MatchOut(_Model):
    matched_fraction: float
    matched_points: int
    data_points: int
    variance: float | None


class CandidateOut(_Model):
    room_id: int
    matched_fraction: float
    pose: Pose


class AnnotationOut(_Model):
    id: int
    kind: str
    label: str
    x: float
    y: float


class ScanOut(_Model):
    """The answer to a scan: ``outcome`` is recognized, new_room, ambiguous or unrecognized."""

    scan_id: int | None
    outcome: str
    room_id: int | None
    pose: Pose | None
    match: MatchOut | None
    candidates: list[CandidateOut]
    searched: str | None
    annotations: list[AnnotationOut]
    discriminating: list[list[float]]
    founded_room_id: int | None = None
    pending: bool = False


class DecisionCandidate(_Model):
    """One candidate of a stored scan's decision (pose in that room's frame)."""

    room_id: int
    pose: Pose
    matched_fraction: float
    variance: float | None


class ScanDetail(_Model):
    id: int
    robot_id: str
    taken_at: datetime
    received_at: datetime
    mode: str
    hint: str
    points: list[list[float]] | None
    segments: list[list[float]] | None
    outcome: str | None
    searched: str | None
    room_id: int | None
    pose: Pose | None
    match: MatchOut | None
    processed_at: datetime | None
    merge_state: str | None = None
    candidates: list[DecisionCandidate] | None = None
    discriminating: list[list[float]] | None = None
    latency_ms: float | None = None


class ScanSummary(_Model):
    """A scan as ``GET /v1/scans`` lists it: its outcome, not its features."""

    id: int
    robot_id: str
    taken_at: datetime
    received_at: datetime
    processed_at: datetime | None
    mode: str
    outcome: str | None
    room_id: int | None
    pose: Pose | None
    matched_fraction: float | None
    variance: float | None
    latency_ms: float | None
    n_points: int
    merge_state: str | None


class ScanPage(_Model):
    data: list[ScanSummary]
    count: int
    next_cursor: str | None


# ---- rooms, map, robots ------------------------------------------------------------------


class RoomOut(_Model):
    id: int
    name: str | None
    n_points: int
    version: int
    origin_scan_id: int | None
    created_at: datetime
    updated_at: datetime
    merged_into: int | None


class RoomList(_Model):
    data: list[RoomOut]
    count: int


class RoomDetail(RoomOut):
    points: list[list[float]] = Field(description="[[x, y, weight]] in the room frame")
    annotations: list[AnnotationOut]


class MapRoom(_Model):
    id: int
    name: str | None


class EdgeOut(_Model):
    id: int
    a: int
    b: int
    kind: str
    traversals: int
    transform: Pose | None = None
    sigma_m: float | None = None
    sigma_rad: float | None = None
    observations: int = 0


class MapOut(_Model):
    rooms: list[MapRoom]
    edges: list[EdgeOut]


class HypothesisOut(_Model):
    room_id: int
    pose: Pose
    matched_fraction: float
    confirmed: bool


class RobotOut(_Model):
    robot_id: str
    room_id: int | None
    pose: Pose | None
    last_scan_id: int | None
    updated_at: datetime
    hypotheses: list[HypothesisOut] = Field(default_factory=list)
    last_taken_at: datetime | None = None


class RobotPage(_Model):
    data: list[RobotOut]
    count: int
    next_cursor: str | None


class RoomVersionOut(_Model):
    """One version of a room's model and its ``cause``: founded, scan, merge, merged_into or
    decay."""

    version: int
    at: datetime
    cause: str
    n_points: int
    total_weight: float
    scan_ids: list[int]
    other_room_id: int | None
    pruned_points: int | None


# ---- admin and system --------------------------------------------------------------------


class MergeJobOut(_Model):
    merged: int
    compared: int
    refused_by_map: int = 0
    handed: int = 0
    look_alikes: int = 0
    look_alike_ms_per_room: float = 0.0
    ran: bool


class DecayJobOut(_Model):
    rooms: int
    pruned_points: int
    ran: bool


class MergeOut(_Model):
    survivor: int
    absorbed: int
    survivor_origin_scan_id: int | None
    absorbed_origin_scan_id: int | None
    transform: Pose
    at: datetime


class MergeList(_Model):
    data: list[MergeOut]
    count: int


class LookAlikeOut(_Model):
    """Another place the room's model fits that is not the same place: ``other_from_room``
    maps the room's frame into the other room's where the two look alike."""

    other_room_id: int
    other_from_room: Pose
    share: float
    found_at: datetime


class LookAlikeList(_Model):
    data: list[LookAlikeOut]
    count: int


class RoomHistoryOut(_Model):
    room_id: int
    merged_into: int | None
    data: list[RoomVersionOut]
    count: int
    next_cursor: str | None
    merges: list[MergeOut]
    absorbed_by: MergeOut | None


class JobRunOut(_Model):
    id: int
    job: str
    status: str
    trigger: str
    started_at: datetime
    finished_at: datetime
    duration_s: float
    holder: str
    detail: dict[str, Any]


class JobRunPage(_Model):
    data: list[JobRunOut]
    count: int
    next_cursor: str | None


class StatsOut(_Model):
    rooms: int
    rooms_merged: int
    model_points: int
    scans: int
    scans_by_outcome: dict[str, int]
    robots: int
    edges: int
    annotations: int
    merges: int
    last_job_runs: dict[str, Any]


class HealthOut(_Model):
    status: str


class VersionOut(_Model):
    version: str
    python: str
    git_sha: str


class ReadyOut(_Model):
    status: str
    checks: dict[str, str]
