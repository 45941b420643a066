"""Response models of the paged lists and the histories (docs/api.md is the contract): every
list answers ``{data, count, next_cursor}``; ``count`` is how many match in all, and
``next_cursor`` (null on the last page) asks for the next page."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import AwareDatetime, BaseModel, Field

from service.api.schemas import MergeOut, Pose, RobotOut

COUNT = "How many items match, over every page."
NEXT = "Pass as ?cursor= for the next page; null on the last page."


class ScanSummary(BaseModel):
    """A scan as listed: its outcome, not its features."""

    id: int
    robot_id: str
    taken_at: AwareDatetime
    received_at: AwareDatetime
    processed_at: AwareDatetime | None = Field(description="null while processing")
    mode: str
    outcome: str | None = Field(description="null while the scan is being processed")
    room_id: int | None
    pose: Pose | None
    matched_fraction: float | None
    variance: float | None = Field(description="transform variance, m^2")
    latency_ms: float | None = Field(
        description="processing time, ms (null for scans stored before it was kept)"
    )
    n_points: int = Field(description="features uploaded (points, or segments)")
    merge_state: Literal["pending", "applied", "discarded"] | None


class ScanPage(BaseModel):
    data: list[ScanSummary] = Field(description="Newest first.")
    count: int = Field(description=COUNT)
    next_cursor: str | None = Field(description=NEXT)


class RobotPage(BaseModel):
    data: list[RobotOut] = Field(description="By robot id.")
    count: int = Field(description=COUNT)
    next_cursor: str | None = Field(description=NEXT)


class JobRunOut(BaseModel):
    id: int
    job: str = Field(description="merge-duplicates or decay")
    status: Literal["ok", "failed", "refused"]
    trigger: str = Field(description="schedule or admin")
    started_at: AwareDatetime
    finished_at: AwareDatetime
    duration_s: float
    holder: str = Field(description="The daemon that ran it (host:pid:daemon/run).")
    detail: dict[str, Any] = Field(
        description="The run's answer (what it merged, pruned), its error, or who held the job."
    )


class JobRunPage(BaseModel):
    data: list[JobRunOut] = Field(description="Newest first.")
    count: int = Field(description=COUNT)
    next_cursor: str | None = Field(description=NEXT)


class RoomVersionOut(BaseModel):
    version: int
    at: AwareDatetime
    cause: Literal["founded", "scan", "merge", "merged_into", "decay"]
    n_points: int
    total_weight: float = Field(description="Sum of the stored weights (before decay on read).")
    scan_ids: list[int] = Field(
        description="founded: the origin scan; scan: the scans merged into the model."
    )
    other_room_id: int | None = Field(
        description="merge: the room absorbed; merged_into: the room that absorbed this one."
    )
    pruned_points: int | None = Field(description="decay: the points pruned.")


class RoomHistoryOut(BaseModel):
    room_id: int
    merged_into: int | None
    data: list[RoomVersionOut] = Field(description="The model's versions, newest first.")
    count: int = Field(description=COUNT)
    next_cursor: str | None = Field(description=NEXT)
    merges: list[MergeOut] = Field(description="The merges this room absorbed, oldest first.")
    absorbed_by: MergeOut | None = Field(description="The merge that absorbed this room.")
