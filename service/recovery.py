"""Crash recovery: scans stored but never processed (the daemon stopped between storing a
scan and recording its outcome) are processed at start-up, in arrival order, through the
pipeline as if just received; one that cannot be processed now is marked ``failed``."""

from __future__ import annotations

import logging
from datetime import datetime
from typing import Literal, cast

from service.domain import FeatureKind
from service.pipeline import Pipeline, ScanInput
from service.store import FAILED, Invalid, ScanRecord, Store, VersionConflict

log = logging.getLogger("roomrec.recovery")


class Recovery:
    """Processes the pending scans of one store with one pipeline."""

    def __init__(self, *, store: Store, pipeline: Pipeline) -> None:
        self.store = store
        self.pipeline = pipeline

    def run(self, *, received_before: datetime) -> dict[str, int]:
        """Process every scan pending since before ``received_before``: how many were
        ``processed`` and how many ``failed``."""
        counts = {"processed": 0, "failed": 0}
        while batch := self.store.pending_scans(received_before=received_before):
            for scan in batch:
                counts[self._one(scan)] += 1
        if any(counts.values()):
            log.info(
                "recovery: %d pending scans processed, %d failed",
                counts["processed"],
                counts["failed"],
                extra={"event": "recovery", **counts},
            )
        return counts

    def _one(self, scan: ScanRecord) -> Literal["processed", "failed"]:
        """Process one pending scan, or mark it failed with the reason in the log."""
        try:
            self.pipeline.handle(_input(scan))
            return "processed"
        except (Invalid, VersionConflict, ValueError) as exc:
            reason = str(exc)
        except Exception as exc:  # a bug must not leave the scan pending forever
            log.exception("recovery of scan %s failed", scan.id)
            reason = f"internal error ({type(exc).__name__})"
        self.store.fail_scan(scan.id)
        log.warning(
            "pending scan %d failed: %s",
            scan.id,
            reason,
            extra={"event": "scan_failed", "scan_id": scan.id, "outcome": FAILED, "reason": reason},
        )
        return "failed"


def _input(scan: ScanRecord) -> ScanInput:
    """The pipeline's input of a stored scan (its odometry was not stored: not checked)."""
    return ScanInput(
        robot_id=scan.robot_id,
        taken_at=scan.taken_at,
        mode=scan.mode,
        hint=scan.hint,
        feature_kind=cast(FeatureKind, scan.feature_kind),
        features=scan.features,
        stored_id=scan.id,
    )
