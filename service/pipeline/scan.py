"""A scan as the pipeline takes it in, and what it answers."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime

import numpy as np

from roomrec_core import Candidate, Match, Pose2
from roomrec_core.geometry import FloatArray
from service.domain import FeatureKind, Hint, Mode
from service.store import AnnotationRecord, CandidateRecord, MatchRecord, NewScan, ScanReport


@dataclass(frozen=True, eq=False)
class ScanInput:
    """A validated scan as the robot sent it.

    ``features`` is (N, 2) groundplane points or (N, 6) segments, in the scan frame;
    ``odometry`` is this scan's frame in the robot's previous scan's frame; the time between
    two scans bounds the robot's motion only when both carry the robot's own ``taken_at``.
    """

    robot_id: str
    taken_at: datetime
    mode: Mode
    hint: Hint
    feature_kind: FeatureKind
    features: FloatArray
    images: tuple[tuple[str, bytes], ...] = ()
    odometry: Pose2 | None = None
    clock_from_robot: bool = True  # False: taken_at is when the daemon received it

    @property
    def robot_time(self) -> datetime | None:
        """When the robot says it took the scan (``None``: it did not say)."""
        return self.taken_at if self.clock_from_robot else None

    @property
    def viewpoint_xy(self) -> tuple[float, float] | None:
        """Where the scan was taken, in its frame, when it was taken from one spot: a stereo
        scan (segments) turns in place at its origin; groundplane points may be a view
        pasted along a path, with no one spot (``None``)."""
        return (0.0, 0.0) if self.feature_kind == "segments" else None

    # Recovery (service.recovery): the id of a scan stored before a restart, processed now.
    stored_id: int | None = None
    # when the daemon read the scan (time.perf_counter, s): its latency runs from here
    read_at_s: float = field(default_factory=time.perf_counter)

    def new_scan(self) -> NewScan:
        """The scan as the store keeps it."""
        return NewScan(
            robot_id=self.robot_id,
            taken_at=self.taken_at,
            mode=self.mode,
            hint=self.hint,
            feature_kind=self.feature_kind,
            features=self.features,
            images=self.images,
        )


@dataclass(frozen=True, eq=False)
class ScanResult:
    """What the robot is told about its scan. Annotations and ``discriminating`` are in
    the scan frame."""

    scan_id: int | None
    outcome: str
    room_id: int | None
    pose: Pose2 | None
    match: MatchRecord | None
    candidates: tuple[Candidate, ...]
    searched: str | None
    annotations: tuple[AnnotationRecord, ...] = ()
    discriminating: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    pending: bool = False  # a recognition whose merge waits for the next scans
    founded_room_id: int | None = None  # a room a recognition also founded


def match_record(m: Match | None) -> MatchRecord | None:
    if m is None:
        return None
    return MatchRecord(
        matched_fraction=float(m.matched_fraction),
        matched_points=int(m.matched_points),
        data_points=int(m.data_points),
        variance=float(m.variance),
    )


def scan_report(
    scan: ScanInput,
    candidates: Sequence[Candidate] = (),
    discriminating: FloatArray | None = None,
) -> ScanReport:
    """What the store keeps of a scan's decision for the dashboard: every candidate (the
    variance ``None`` where it is not known, as for a tracker's hypotheses), the
    discriminating places and the time since the scan was read, ms."""
    kept = tuple(
        CandidateRecord(
            c.room_id,
            c.match.pose,
            float(c.match.matched_fraction),
            float(c.match.variance) if math.isfinite(c.match.variance) else None,
        )
        for c in candidates
    )
    places = np.empty((0, 2)) if discriminating is None else discriminating
    return ScanReport(kept, places, (time.perf_counter() - scan.read_at_s) * 1000.0)
