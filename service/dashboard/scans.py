"""A scan's page: the scan drawn over the model it matched at the recognized pose (matched and
unmatched cells), its numbers (share, variance, latency) and, for an ambiguous answer, each
candidate's overlay and the discriminating places."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roomrec_core import model as core_model
from roomrec_core.features import project_segments
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.overlay import overlay
from service.drawing import RoomPicture, overlay_svg
from service.settings import Settings
from service.store import NotFound, ScanRecord, Store


@dataclass(frozen=True)
class CandidateView:
    """One place the scan may have been taken: the room, the pose, the share the
    recognition found, the overlay drawn there now (``svg``; None when the room is gone)
    and the share of that overlay against the room's current model."""

    room_id: int
    pose: Pose2
    matched_fraction: float
    variance: float | None
    svg: str | None
    share_now: float | None
    note: str = ""


@dataclass(frozen=True)
class ScanView:
    scan: ScanRecord
    n_points: int
    latency_ms: float | None
    overlays: Sequence[CandidateView]
    discriminating_scan_xy: FloatArray
    radius_m: float


def scan_points(scan: ScanRecord) -> FloatArray:
    """The scan's groundplane points, scan frame: as sent, or its segments through the
    memo's filter (as the pipeline does)."""
    if scan.feature_kind == "segments":
        return project_segments(scan.features)
    return scan.features


def _places(scan: ScanRecord) -> list[tuple[int, Pose2, float, float | None]]:
    """Where to lay the scan: each candidate of its report (best first), else the room and
    pose it is stored with."""
    report = scan.report
    if report is not None and report.candidates:
        return [(c.room_id, c.pose, c.matched_fraction, c.variance) for c in report.candidates]
    if scan.room_id is not None and scan.pose is not None:
        share = scan.match.matched_fraction if scan.match is not None else 0.0
        variance = scan.match.variance if scan.match is not None else None
        return [(scan.room_id, scan.pose, share, variance)]
    return []


def _candidate(
    store: Store,
    settings: Settings,
    points: FloatArray,
    place: tuple[int, Pose2, float, float | None],
    discriminating: FloatArray,
) -> CandidateView:
    room_id, pose, share, variance = place
    try:
        state = store.get_room(room_id)
    except NotFound:
        return CandidateView(room_id, pose, share, variance, None, None, "the room is gone")
    model = state.model
    weights = core_model.current_weights(
        model, now_s=store.clock().timestamp(), config=settings.maintenance_config()
    )
    title = f"scan over {state.record.name or f'room {room_id}'}"
    picture = RoomPicture(room_id, title, model.points_xy, weights, model.cell_size_m)
    laid = overlay(
        model.points_xy,
        points,
        pose,
        radius_m=settings.match_radius_m,
        cell_size_m=model.cell_size_m,
    )
    note = f"merged into room {state.record.merged_into}" if state.record.merged_into else ""
    svg = overlay_svg(
        picture, laid, room_from_scan=pose, discriminating_scan_xy=discriminating, title=title
    )
    return CandidateView(room_id, pose, share, variance, svg, laid.matched_fraction, note)


def scan_view(store: Store, settings: Settings, scan_id: int) -> ScanView:
    """Read scan ``scan_id`` and lay it over every place it was matched to."""
    scan = store.get_scan(scan_id)
    points = scan_points(scan)
    report = scan.report
    discriminating = report.discriminating if report is not None else np.empty((0, 2))
    overlays = [
        _candidate(store, settings, points, place, discriminating) for place in _places(scan)
    ]
    return ScanView(
        scan=scan,
        n_points=len(points),
        latency_ms=report.latency_ms if report is not None else None,
        overlays=overlays,
        discriminating_scan_xy=discriminating,
        radius_m=settings.match_radius_m,
    )
