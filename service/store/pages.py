"""What the paged lists and the histories hand out: a page, the scans' filter and summaries,
job runs, a room's versions."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any, Generic, TypeVar

from roomrec_core import Pose2
from service.store.records import MergeRecord, ModelChange

T = TypeVar("T")


@dataclass(frozen=True)
class ScanSummary:
    """A scan as listed: its outcome, never its features (``n_features`` counts them)."""

    id: int
    robot_id: str
    taken_at: datetime
    received_at: datetime
    processed_at: datetime | None
    mode: str
    outcome: str | None
    room_id: int | None
    pose: Pose2 | None
    matched_fraction: float | None
    variance: float | None
    latency_ms: float | None
    n_features: int
    merge_state: str | None


@dataclass(frozen=True)
class ScanFilter:
    """Which scans to list: each field given narrows the list (``since`` <= taken_at <
    ``until``; ``outcome`` "pending" is a scan not processed yet)."""

    robot_id: str | None = None
    outcome: str | None = None
    room_id: int | None = None
    since: datetime | None = None
    until: datetime | None = None


@dataclass(frozen=True)
class Page(Generic[T]):
    """One page of a list, newest first (robots: by id): ``count`` is how many match in
    all, ``next_cursor`` continues after the last item (``None`` on the last page)."""

    items: tuple[T, ...]
    count: int
    next_cursor: str | None


@dataclass(frozen=True)
class JobRunRecord:
    """One recorded run of a job (``status``: ok, failed or refused)."""

    id: int
    job: str
    status: str
    trigger: str
    holder: str
    detail: dict[str, Any]
    started_at: datetime
    finished_at: datetime

    @property
    def duration_s(self) -> float:
        return (self.finished_at - self.started_at).total_seconds()


@dataclass(frozen=True)
class RoomVersionRecord:
    """A room's model at one version: its size, its total weight (stored weights, before
    the decay applied on reading) and why it changed."""

    version: int
    at: datetime
    n_points: int
    total_weight: float
    change: ModelChange


@dataclass(frozen=True)
class RoomHistory:
    """A room's versions (a page, newest first), the merges it absorbed (oldest first) and
    the merge that absorbed it, if one did."""

    room_id: int
    merged_into: int | None
    versions: Page[RoomVersionRecord]
    merges: tuple[MergeRecord, ...]
    absorbed_by: MergeRecord | None
