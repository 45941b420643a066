"""Scan bodies and stored rooms for the service tests (deterministic, from an explicit
Generator)."""

from __future__ import annotations

from typing import Any

import numpy as np

from roomrec_core import Pose2, RoomModel
from service.store import Store


def room_points(rng: np.random.Generator, *, n: int = 60, width_m: float = 8.0) -> np.ndarray:
    """Irregular groundplane features of a room, room frame."""
    return rng.uniform([0.0, 0.0], [width_m, width_m * 0.7], size=(n, 2))


def seen_from(points_room: np.ndarray, room_from_scan: Pose2) -> np.ndarray:
    """The room's features as a robot at ``room_from_scan`` sees them (scan frame)."""
    return room_from_scan.inverse().apply(points_room)


def body(points: np.ndarray | list[list[float]], **fields: Any) -> dict[str, Any]:
    pts = points.tolist() if isinstance(points, np.ndarray) else points
    return {"robot_id": "r1", "points": pts, **fields}


def separated_points(rng: np.random.Generator, n: int, *, min_gap_m: float = 1.0) -> np.ndarray:
    """``n`` features at least ``min_gap_m`` apart: each its own grid cell in any frame."""
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform([0.0, 0.0], [12.0, 9.0])
        if all(np.linalg.norm(p - q) >= min_gap_m for q in pts):
            pts.append(p)
    return np.array(pts)


def found_room(store: Store, points: np.ndarray, *, robot: str = "r1", seen_s: float = 0.0) -> int:
    """Store a new_room scan of ``points`` and the room it founds, as the pipeline would; the
    room's id."""
    scan_id, _ = store.receive_scan(
        hint_room_id=None,
        robot_id=robot,
        taken_at=store.clock(),
        mode="new_room",
        hint="absent",
        feature_kind="points",
        features=points,
    )
    room_id = store.record_outcome(
        scan_id=scan_id,
        robot_id=robot,
        outcome="new_room",
        searched=None,
        room_id=None,
        pose=Pose2(),
        match=None,
        new_room=RoomModel.from_points(points, seen_at_s=seen_s),
        move_robot=True,
    )
    assert room_id is not None
    return room_id
