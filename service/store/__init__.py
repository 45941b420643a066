"""The only code that queries or commits: one :class:`Store` facade over the aggregates.

``scans`` (the per-scan fast path), ``rooms`` (rooms and annotations), ``map`` (edges and
robots), ``maintenance`` (merges, job runs, statistics), ``leases`` (one run of a job at a
time), ``recovery`` (pending scans, the write check) and ``keys`` (API keys) share one
engine, one model cache and one set of prebuilt statements (``base``).
"""

from __future__ import annotations

from service.store.cache import MODEL_CACHE_ROOMS, ModelCache
from service.store.errors import Conflict, Invalid, JobBusy, NotFound, VersionConflict
from service.store.keys import KeyStore, prefix_of, secret_matches
from service.store.leases import JobHold, LeaseStore
from service.store.maintenance import MaintenanceStore
from service.store.map import MapStore
from service.store.records import (
    AnnotationRecord,
    Clock,
    EdgeRecord,
    KeyRecord,
    MatchRecord,
    MergeRecord,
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
    SearchContext,
    TrackState,
    VersionedModel,
    utc_now,
)
from service.store.recovery import FAILED, RecoveryStore
from service.store.rooms import RoomStore
from service.store.scans import ScanStore


class Store(ScanStore, RoomStore, MapStore, MaintenanceStore, LeaseStore, RecoveryStore, KeyStore):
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
    "AnnotationRecord",
    "Clock",
    "FAILED",
    "Conflict",
    "EdgeRecord",
    "Invalid",
    "JobBusy",
    "JobHold",
    "KeyRecord",
    "MatchRecord",
    "MergeRecord",
    "ModelCache",
    "ModelKey",
    "ModelUpdate",
    "NewRoom",
    "NewScan",
    "NotFound",
    "PendingScan",
    "RobotDeadReckoned",
    "RobotFixed",
    "RobotRecord",
    "RoomRecord",
    "RoomState",
    "ScanOutcome",
    "ScanRecord",
    "SearchContext",
    "Store",
    "TrackState",
    "VersionConflict",
    "VersionedModel",
    "prefix_of",
    "secret_matches",
    "utc_now",
]
