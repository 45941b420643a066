"""Request and response models of the HTTP API (docs/api.md is the contract)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field

from service.domain import Mode

Finite = Annotated[float, Field(allow_inf_nan=False)]

# The largest id the database holds: an Integer column is 32 bits on PostgreSQL (SQLite's
# 64), so 2^31 - 1 is one bound for both. Larger ids are answered 422, never sent to SQL.
MAX_ID = 2**31 - 1
DbId = Annotated[int, Field(ge=1, le=MAX_ID, description="An id (1 to 2^31 - 1).")]


class ErrorOut(BaseModel):
    detail: str = Field(description="What is wrong and how to fix it.")


class Pose(BaseModel):
    """The scan frame in the room frame: ``p_room = R(theta) @ p_scan + [x, y]``."""

    x: float = Field(description="metres")
    y: float = Field(description="metres")
    theta: float = Field(description="radians, counter-clockwise")


# ---- scans ---------------------------------------------------------------------------


class RoomHint(BaseModel):
    room_id: int = Field(
        ge=1, le=MAX_ID, description="The room the robot believes it is in (1 to 2^31 - 1)."
    )


class OdometryIn(BaseModel):
    """The robot's own motion since its previous scan: this scan's frame in the previous
    scan's frame (REP-103), from wheel odometry or dead reckoning."""

    x: Finite = Field(description="metres, forward")
    y: Finite = Field(description="metres, left")
    theta: Finite = Field(
        ge=-2 * math.pi, le=2 * math.pi, description="radians, counter-clockwise, |theta| <= 2 pi"
    )


class ScanMeta(BaseModel):
    """The fields of a scan other than its features."""

    robot_id: str = Field(min_length=1, max_length=200, description="Who took the scan.")
    taken_at: AwareDatetime | None = Field(
        None, description="When it was taken (RFC 3339 with a zone); default: server clock."
    )
    mode: Mode = Field("localize", description="localize, query, new_room or extend_room.")
    hint: RoomHint | None = Field(
        None,
        description="Absent: the robot's last room and its neighbours; null: the robot is "
        "lost, every room is searched; {room_id}: that room and its neighbours.",
    )
    odometry: OdometryIn | None = Field(
        None,
        description="Optional: the robot's motion since its previous scan. A recognition "
        "in the robot's room that disagrees with where this motion puts it (beyond a drift "
        "that grows with the distance travelled) is answered ambiguous, and an ambiguous "
        "scan moves the robot's pose by it (dead reckoning).",
    )


class ScanIn(ScanMeta):
    points: list[list[float]] | None = Field(
        None, description="Groundplane features [[x, y], ...] in the scan frame, metres."
    )
    segments: list[list[float]] | None = Field(
        None,
        description="3-D segments [[x1, y1, z1, x2, y2, z2], ...] in the scan frame, metres.",
    )


class CameraIn(BaseModel):
    fx: Finite = Field(description="focal length, pixels")
    fy: Finite = Field(description="focal length, pixels")
    cx: Finite = Field(description="principal point, pixels")
    cy: Finite = Field(description="principal point, pixels")
    baseline_m: Finite = Field(description="distance between the two cameras, metres")
    height_m: Finite = Field(description="height of the optical axis above the floor, metres")


class StereoViewIn(BaseModel):
    heading_deg: Finite = Field(description="Counter-clockwise rotation from view 0, degrees.")
    left: str = Field(min_length=1, description="Name of the part holding the left image.")
    right: str = Field(min_length=1, description="Name of the part holding the right image.")


class StereoMeta(ScanMeta):
    camera: CameraIn
    views: list[StereoViewIn] = Field(min_length=1)


class MatchOut(BaseModel):
    matched_fraction: float
    matched_points: int
    data_points: int
    variance: float | None = Field(description="transform variance, m^2")


class CandidateOut(BaseModel):
    room_id: int
    matched_fraction: float
    pose: Pose


class AnnotationOut(BaseModel):
    id: int
    kind: str
    label: str
    x: float
    y: float


class ScanOut(BaseModel):
    scan_id: int | None
    outcome: Literal["recognized", "new_room", "ambiguous", "unrecognized"]
    room_id: int | None
    pose: Pose | None
    match: MatchOut | None
    candidates: list[CandidateOut]
    searched: Literal["hint", "all"] | None
    annotations: list[AnnotationOut] = Field(description="The room's annotations, scan frame.")
    discriminating: list[list[float]] = Field(
        description="(ambiguous only) where, in the scan frame, the candidates differ: "
        "distinct cells, nearest first."
    )
    founded_room_id: int | None = Field(
        None,
        description="(recognized only) a room this scan also founded, its frame the scan's: "
        "the robot was recognized far out in its room and goes on in a new room linked to it "
        "(GET /v1/map has the edge's transform).",
    )
    pending: bool = Field(
        False,
        description="The recognition is not merged yet: it waits for the robot's next scans "
        "to confirm it along its motion (a lost robot's first recognition).",
    )


class DecisionCandidate(BaseModel):
    room_id: int
    pose: Pose = Field(description="The scan frame in that room's frame.")
    matched_fraction: float
    variance: float | None = Field(description="transform variance, m^2 (null: not known)")


class ScanDetail(BaseModel):
    id: int
    robot_id: str
    taken_at: AwareDatetime
    received_at: AwareDatetime
    mode: Mode
    hint: str = Field(description='"absent", "null" or the hinted room id')
    points: list[list[float]] | None
    segments: list[list[float]] | None
    outcome: str | None = Field(description="null while the scan is being processed")
    searched: str | None
    room_id: int | None
    pose: Pose | None
    match: MatchOut | None
    processed_at: AwareDatetime | None
    merge_state: Literal["pending", "applied", "discarded"] | None = Field(
        None,
        description="A recognition that waited for confirmation: pending, applied (merged "
        "into its room) or discarded (refuted); null for every other scan.",
    )
    candidates: list[DecisionCandidate] | None = Field(
        None,
        description="Every candidate of the decision, best first (null for a scan stored "
        "before they were kept, or still processing).",
    )
    discriminating: list[list[float]] | None = Field(
        None, description="(ambiguous) where, in the scan frame, the candidates differ."
    )
    latency_ms: float | None = Field(
        None, description="Processing time, ms: from reading the scan to writing its outcome."
    )


# ---- rooms -----------------------------------------------------------------------------


class RoomOut(BaseModel):
    id: int
    name: str | None
    n_points: int
    version: int
    origin_scan_id: int | None
    created_at: AwareDatetime
    updated_at: AwareDatetime
    merged_into: int | None


class RoomList(BaseModel):
    data: list[RoomOut]
    count: int


class RoomDetail(RoomOut):
    points: list[list[float]] = Field(description="[[x, y, weight]] in the room frame")
    annotations: list[AnnotationOut]


class LookAlikeOut(BaseModel):
    """Another place the room's model fits that is not the same place (found by the merge
    job); a lost robot must tell the room from it."""

    other_room_id: int = Field(description="The other room (the room itself: turned or moved)")
    other_from_room: Pose = Field(
        description="Maps the room's frame into the other room's where the two look alike"
    )
    share: float = Field(description="Share of the smaller model matched, in [0, 1]")
    found_at: AwareDatetime


class LookAlikeList(BaseModel):
    data: list[LookAlikeOut]
    count: int


class RoomPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str | None = Field(max_length=200)


class AnnotationIn(BaseModel):
    kind: str = Field(min_length=1, max_length=50, description='e.g. "door", "charger"')
    label: str = Field("", max_length=200)
    x: Finite = Field(description="metres, room frame")
    y: Finite = Field(description="metres, room frame")


# ---- map and robots -------------------------------------------------------------------


class MapRoom(BaseModel):
    id: int
    name: str | None


class EdgeOut(BaseModel):
    id: int
    a: int
    b: int
    kind: str
    traversals: int
    transform: Pose | None = Field(
        None,
        description="a_from_b: maps room b's frame into room a's, as robots crossing the edge "
        "measured it (null until measured); lays the building out in one frame.",
    )
    sigma_m: float | None = Field(None, description="Uncertainty of the transform, metres.")
    sigma_rad: float | None = Field(None, description="Uncertainty of its heading, radians.")
    observations: int = Field(0, description="Crossings that measured the transform.")


class MapOut(BaseModel):
    rooms: list[MapRoom]
    edges: list[EdgeOut]


class EdgeIn(BaseModel):
    a: DbId
    b: DbId
    kind: str = Field("door", min_length=1, max_length=50)


class HypothesisOut(BaseModel):
    room_id: int
    pose: Pose
    matched_fraction: float = Field(description="Share of the last scan matched there.")
    confirmed: bool = Field(description="True for the robot's tracked place.")


class RobotOut(BaseModel):
    robot_id: str
    room_id: int | None
    pose: Pose | None
    last_scan_id: int | None
    updated_at: AwareDatetime
    hypotheses: list[HypothesisOut] = Field(
        default_factory=list,
        description="Where the tracker believes the robot may be (one confirmed entry while "
        "it is tracked; several unconfirmed ones while it tells look-alike places apart).",
    )
    last_taken_at: AwareDatetime | None = Field(
        None, description="When its last stored scan was taken."
    )


# ---- admin ---------------------------------------------------------------------------------


class MergeJobOut(BaseModel):
    merged: int = Field(description="Rooms absorbed into another.")
    compared: int = Field(description="Pairs of rooms compared.")
    refused_by_map: int = Field(
        0,
        description="Duplicate pairs not merged because the map's edge transforms relate the "
        "two rooms differently (look-alike places, not one place).",
    )
    handed: int = Field(
        0,
        description="Pairs of rooms recognitions found to be one place, handed to this run "
        "(tried after the duplicate finder's), if still one place on the current models.",
    )
    look_alikes: int = Field(
        0,
        description="Look-alike records written (each room's fits elsewhere that are not the "
        "same place; GET /v1/rooms/{room_id}/look-alikes).",
    )
    look_alike_ms_per_room: float = Field(
        0.0, description="Time to find the look-alikes, per active room (milliseconds)."
    )
    ran: bool = Field(
        description="Always true: a run refused because the job is running answers 409."
    )


class DecayJobOut(BaseModel):
    rooms: int = Field(description="Rooms whose model changed.")
    pruned_points: int
    ran: bool = Field(
        description="Always true: a run refused because the job is running answers 409."
    )


class MergeOut(BaseModel):
    survivor: int
    absorbed: int
    survivor_origin_scan_id: int | None
    absorbed_origin_scan_id: int | None
    transform: Pose = Field(description="Maps the absorbed room's frame into the survivor's.")
    at: AwareDatetime


class MergeList(BaseModel):
    data: list[MergeOut]
    count: int


class StatsOut(BaseModel):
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


class HealthOut(BaseModel):
    status: Literal["ok"] = Field(description="The process serves (liveness).")


class ReadyOut(BaseModel):
    status: Literal["ready"]
    checks: dict[str, str] = Field(
        description='Each readiness check (migrations, kernels, recovery, database) and "ok".'
    )


class VersionOut(BaseModel):
    version: str = Field(description="The roomrec package's version.")
    python: str = Field(description="The Python the daemon runs on, e.g. `3.11.7`.")
    git_sha: str = Field(
        description="The commit it was built from (`ROOMREC_GIT_SHA`, or the checkout's), "
        "or `unknown`."
    )
