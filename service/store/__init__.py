"""The only code that queries or commits: one :class:`Store` facade over the aggregates.

``scans`` (the per-scan fast path), ``scan_log`` (reading scans: one, the paged list, their
reports), ``rooms`` (rooms and annotations), ``history`` (each room's versions), ``map``
(edges and robots), ``maintenance`` (merges, job runs, statistics), ``leases`` (one run of a
job at a time), ``recovery`` (pending scans, the write check), ``keys`` (API keys) and
``usage`` (the database's size) share one engine, one model cache and one set of prebuilt
statements (``base``); ``records`` and ``pages`` are what they take in and hand out.
"""

from __future__ import annotations

from service.store.cache import MODEL_CACHE_ROOMS, ModelCache
from service.store.errors import Conflict, Invalid, JobBusy, NotFound, VersionConflict
from service.store.history import HistoryStore
from service.store.keys import KeyStore, prefix_of, secret_matches
from service.store.leases import JobHold, LeaseStore
from service.store.look_alikes import LookAlikeRecord, LookAlikeStore
from service.store.maintenance import MaintenanceStore
from service.store.map import MapStore
from service.store.pages import (
    JobRunRecord,
    Page,
    RoomHistory,
    RoomVersionRecord,
    ScanFilter,
    ScanSummary,
)
from service.store.records import (
    AnnotationRecord,
    CandidateRecord,
    Clock,
    EdgeRecord,
    KeyRecord,
    MatchRecord,
    MergeRecord,
    ModelChange,
    ModelKey,
    ModelUpdate,
    NewRoom,
    NewScan,
    PendingScan,
    RobotDeadReckoned,
    RobotFixed,
    RobotRecord,
    RoomRecord,
    RoomState,
    ScanOutcome,
    ScanRecord,
    ScanReport,
    SearchContext,
    TrackState,
    VersionedModel,
    utc_now,
)
from service.store.recovery import FAILED, RecoveryStore
from service.store.rooms import RoomStore
from service.store.scan_log import PENDING, ScanLogStore
from service.store.scans import ScanStore
from service.store.usage import UsageStore


class Store(
    ScanStore,
    ScanLogStore,
    RoomStore,
    HistoryStore,
    MapStore,
    MaintenanceStore,
    LookAlikeStore,
    LeaseStore,
    RecoveryStore,
    KeyStore,
    UsageStore,
):
    """Persistence of the world model over one SQLAlchemy engine: every public method is
    one transaction (see the aggregates for what each holds).

    Parameters
    ----------
    engine : Engine
        A migrated database.
    clock : callable, optional
        Returns the current time (timezone-aware); the system clock by default.
    """


__all__ = [
    "MODEL_CACHE_ROOMS",
    "PENDING",
    "AnnotationRecord",
    "CandidateRecord",
    "Clock",
    "FAILED",
    "Conflict",
    "EdgeRecord",
    "Invalid",
    "JobBusy",
    "JobHold",
    "JobRunRecord",
    "KeyRecord",
    "LookAlikeRecord",
    "MatchRecord",
    "MergeRecord",
    "ModelCache",
    "ModelChange",
    "ModelKey",
    "ModelUpdate",
    "NewRoom",
    "NewScan",
    "NotFound",
    "Page",
    "PendingScan",
    "RobotDeadReckoned",
    "RobotFixed",
    "RobotRecord",
    "RoomHistory",
    "RoomRecord",
    "RoomState",
    "RoomVersionRecord",
    "ScanFilter",
    "ScanOutcome",
    "ScanRecord",
    "ScanReport",
    "ScanSummary",
    "SearchContext",
    "Store",
    "TrackState",
    "VersionConflict",
    "VersionedModel",
    "prefix_of",
    "secret_matches",
    "utc_now",
]
