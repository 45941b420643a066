"""The pipeline's log records (logger ``roomrec.scans``): one per scan processed, one per
optimistic update that found its room changed. Their fields are the records' extras (see
:mod:`service.logs`)."""

from __future__ import annotations

import logging

from service.pipeline.scan import ScanInput, ScanResult

log = logging.getLogger("roomrec.scans")


def scan_done(
    scan: ScanInput, result: ScanResult, n_points: int, attempts: int, timings: dict[str, float]
) -> None:
    """The per-scan record: who, how, the outcome, and the time of each step (ms)."""
    if not log.isEnabledFor(logging.INFO):
        return
    log.info(
        "scan %s of %s (%s): %s",
        result.scan_id,
        scan.robot_id,
        scan.mode,
        result.outcome,
        extra={
            "event": "scan",
            "scan_id": result.scan_id,
            "robot_id": scan.robot_id,
            "mode": scan.mode,
            "hint": scan.hint.text,
            "searched": result.searched,
            "outcome": result.outcome,
            "room_id": result.room_id,
            "points": n_points,
            "candidates": len(result.candidates),
            "attempts": attempts,
            **{k: round(v, 2) for k, v in timings.items()},
        },
    )


def update_conflict(scan: ScanInput, room_id: int, version: int, attempt: int) -> None:
    """Another writer updated ``room_id`` (read at ``version``) first."""
    log.info(
        "room %d changed during the update (attempt %d); recognizing again",
        room_id,
        attempt,
        extra={
            "event": "update_conflict",
            "robot_id": scan.robot_id,
            "room_id": room_id,
            "read_version": version,
            "attempt": attempt,
        },
    )
