"""Rows <-> records: float64 array columns, model columns, poses.

Arrays (model points, weights, scan features) are stored as little-endian float64 bytes:
decoding one is a ``numpy.frombuffer``, much faster than JSON.
"""

from __future__ import annotations

import json
import math
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import CursorResult

from roomrec_core import Pose2, RoomModel
from roomrec_core.geometry import FloatArray
from roomrec_core.tracking import EdgeTransform, Hypothesis
from service.domain import Hint
from service.store import tables as t
from service.store.records import (
    AnnotationRecord,
    CandidateRecord,
    EdgeRecord,
    MatchRecord,
    ModelChange,
    PendingScan,
    RoomRecord,
    ScanRecord,
    ScanReport,
    TrackState,
)


def pack(arr: np.ndarray) -> bytes:
    """Array -> little-endian float64 bytes."""
    return np.ascontiguousarray(arr, dtype="<f8").tobytes()


def unpack(data: bytes, columns: int = 1) -> FloatArray:
    """Little-endian float64 bytes -> array of shape (N,) or (N, columns)."""
    arr = np.frombuffer(data, dtype="<f8").astype(np.float64)
    return arr if columns == 1 else arr.reshape(-1, columns)


def pose(x: float | None, y: float | None, theta: float | None) -> Pose2 | None:
    """The pose of three nullable columns (``None`` when any is null)."""
    if x is None or y is None or theta is None:
        return None
    return Pose2(x, y, theta)


def pose_columns(p: Pose2 | None, prefix: str = "pose_") -> dict[str, float | None]:
    """``{pose_x, pose_y, pose_theta}`` of a pose (nulls for ``None``)."""
    return {
        f"{prefix}x": p.x if p else None,
        f"{prefix}y": p.y if p else None,
        f"{prefix}theta": p.theta if p else None,
    }


def inserted_id(res: CursorResult[Any]) -> int:
    key = res.inserted_primary_key
    assert key is not None
    return int(key[0])


def decode_model(
    points_xy: bytes,
    weights: bytes,
    last_seen_s: bytes,
    sightings: bytes,
    uses: int,
    cell_size_m: float,
    viewpoints_xy: bytes | None = None,
) -> RoomModel:
    """A room model from its stored columns (no viewpoints when that column is null: a
    room stored before they were kept is scored against all the data, as it was)."""
    return RoomModel(
        points_xy=unpack(points_xy, 2),
        weights=unpack(weights),
        last_seen_s=unpack(last_seen_s),
        sightings=unpack(sightings),
        uses=uses,
        cell_size_m=cell_size_m,
        viewpoints_xy=np.empty((0, 2)) if viewpoints_xy is None else unpack(viewpoints_xy, 2),
    )


def model_columns(model: RoomModel) -> dict[str, Any]:
    """The stored columns of a room model."""
    return {
        "points_xy": pack(model.points_xy),
        "weights": pack(model.weights),
        "last_seen_s": pack(model.last_seen_s),
        "sightings": pack(model.sightings),
        "n_points": len(model),
        "uses": int(model.uses),
        "cell_size_m": float(model.cell_size_m),
        "viewpoints_xy": pack(model.viewpoints_xy) if len(model.viewpoints_xy) else None,
    }


def room_model(row: t.Room) -> RoomModel:
    return decode_model(
        row.points_xy,
        row.weights,
        row.last_seen_s,
        row.sightings,
        row.uses,
        row.cell_size_m,
        row.viewpoints_xy,
    )


def room_record(row: t.Room) -> RoomRecord:
    return RoomRecord(
        id=row.id,
        name=row.name,
        n_points=row.n_points,
        version=row.version,
        origin_scan_id=row.origin_scan_id,
        created_at=row.created_at,
        updated_at=row.updated_at,
        merged_into=row.merged_into,
    )


def scan_record(row: t.Scan) -> ScanRecord:
    match = None
    if row.matched_fraction is not None:
        match = MatchRecord(
            matched_fraction=row.matched_fraction,
            matched_points=row.matched_points or 0,
            data_points=row.data_points or 0,
            variance=row.variance if row.variance is not None else 0.0,
        )
    return ScanRecord(
        id=row.id,
        robot_id=row.robot_id,
        taken_at=row.taken_at,
        received_at=row.received_at,
        mode=row.mode,  # type: ignore[arg-type]
        hint=Hint.from_text(row.hint),
        feature_kind=row.feature_kind,
        features=unpack(row.features, 2 if row.feature_kind == "points" else 6),
        outcome=row.outcome,
        searched=row.searched,
        room_id=row.room_id,
        pose=pose(row.pose_x, row.pose_y, row.pose_theta),
        match=match,
        processed_at=row.processed_at,
        merge_state=row.merge_state,
        report=decode_report(row.candidates, row.discriminating, row.latency_ms),
    )


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def report_columns(report: ScanReport | None) -> dict[str, Any]:
    """The scan columns that keep its report (JSON candidates; NaN and inf as null; all
    null without a report)."""
    if report is None:
        return {"candidates": None, "discriminating": None, "latency_ms": None}
    candidates = [
        {
            "room_id": c.room_id,
            "pose": _pose_json(c.pose),
            "matched_fraction": _finite(c.matched_fraction),
            "variance": _finite(c.variance),
        }
        for c in report.candidates
    ]
    return {
        "candidates": json.dumps(candidates),
        "discriminating": pack(np.asarray(report.discriminating).reshape(-1, 2)),
        "latency_ms": float(report.latency_ms),
    }


def decode_report(
    candidates: str | None, discriminating: bytes | None, latency_ms: float | None
) -> ScanReport | None:
    """A scan's report from its columns (``None`` for a scan stored before it was kept)."""
    if candidates is None or latency_ms is None:
        return None
    return ScanReport(
        candidates=tuple(
            CandidateRecord(
                int(c["room_id"]),
                Pose2(*c["pose"]),
                float(c["matched_fraction"] or 0.0),
                None if c["variance"] is None else float(c["variance"]),
            )
            for c in json.loads(candidates)
        ),
        discriminating=unpack(discriminating, 2) if discriminating else np.empty((0, 2)),
        latency_ms=float(latency_ms),
    )


def annotation_record(row: t.Annotation) -> AnnotationRecord:
    return AnnotationRecord(row.id, row.room_id, row.kind, row.label, row.x, row.y)


def edge_record(row: t.Edge) -> EdgeRecord:
    return EdgeRecord(
        row.id,
        row.a,
        row.b,
        row.kind,
        row.traversals,
        pose(row.tx, row.ty, row.ttheta),
        row.sigma_m,
        row.sigma_rad,
        row.observations or 0,
    )


def edge_transform(
    a: int,
    b: int,
    tx: float | None,
    ty: float | None,
    ttheta: float | None,
    sigma_m: float | None,
    sigma_rad: float | None,
) -> EdgeTransform | None:
    """An edge row's measured transform for the tracker (``None``: not measured)."""
    a_from_b = pose(tx, ty, ttheta)
    if a_from_b is None:
        return None
    return EdgeTransform(
        a,
        b,
        a_from_b,
        sigma_m if sigma_m is not None else 0.1,
        sigma_rad if sigma_rad is not None else 0.0175,
    )


def _pose_json(p: Pose2) -> list[float]:
    return [p.x, p.y, p.theta]


def encode_track(track: TrackState) -> str:
    """A robot's tracker state as the JSON stored in ``robots.track``."""
    return json.dumps(
        {
            "hypotheses": [
                {
                    "room_id": h.room_id,
                    "pose": _pose_json(h.pose),
                    "evidence": h.evidence,
                    "confirmed": h.confirmed,
                    "share": h.share,
                    "scans": h.scans,
                    "lineage": h.lineage,
                }
                for h in track.hypotheses
            ],
            "pending": [
                {
                    "scan_id": p.scan_id,
                    "lineage": p.lineage,
                    "room_id": p.room_id,
                    "pose": _pose_json(p.pose),
                }
                for p in track.pending
            ],
        }
    )


def decode_track(
    text: str | None, last_cells: bytes | None, last_taken_at: datetime | None
) -> TrackState:
    """The tracker state stored with a robot (empty when none is)."""
    cells = unpack(last_cells, 2) if last_cells is not None else None
    if not text:
        return TrackState(last_cells=cells, last_taken_at=last_taken_at)
    doc = json.loads(text)
    hyps = tuple(
        Hypothesis(
            int(h["room_id"]),
            Pose2(*h["pose"]),
            float(h["evidence"]),
            bool(h["confirmed"]),
            float(h["share"]),
            int(h["scans"]),
            int(h["lineage"]),
        )
        for h in doc.get("hypotheses", [])
    )
    pending = tuple(
        PendingScan(int(p["scan_id"]), int(p["lineage"]), int(p["room_id"]), Pose2(*p["pose"]))
        for p in doc.get("pending", [])
    )
    return TrackState(hyps, pending, cells, last_taken_at)


def track_columns(track: TrackState) -> dict[str, Any]:
    """The robot columns that hold its tracker state."""
    return {
        "track": encode_track(track),
        "last_cells": None if track.last_cells is None else pack(track.last_cells),
        "last_taken_at": track.last_taken_at,
    }


def version_row(
    room_id: int, version: int, model: RoomModel, at: datetime, change: ModelChange
) -> dict[str, Any]:
    """The ``room_versions`` row of room ``room_id``'s model at ``version``."""
    return {
        "room_id": room_id,
        "version": version,
        "at": at,
        "cause": change.cause,
        "n_points": len(model),
        "total_weight": float(model.weights.sum()),
        "scan_ids": json.dumps(list(change.scan_ids)),
        "other_room_id": change.other_room_id,
        "pruned_points": change.pruned_points,
    }
