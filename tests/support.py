"""What the service and end-to-end tests share: one client builder (with one-line variants
as fixtures in ``tests/service/conftest.py``), a settable clock, PostgreSQL schemas, database
dumps, and deterministic scan bodies and rooms (from an explicit Generator)."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, select, text, update
from sqlalchemy.engine import Engine, make_url

from roomrec_core import Pose2, RoomModel
from service.api.app import create_app
from service.domain import ABSENT
from service.settings import Settings
from service.store import NewRoom, NewScan, RobotFixed, ScanOutcome, Store, tables

PG_URL_ENV = "ROOMREC_TEST_PG_URL"
T0 = datetime(2026, 1, 5, 8, 0, 0, tzinfo=UTC)


class FakeClock:
    """A settable clock for the daemon (timezone-aware UTC)."""

    def __init__(self, start: datetime = T0) -> None:
        self.now = start

    def __call__(self) -> datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += timedelta(seconds=seconds)


def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'roomrec.db'}"


@contextmanager
def make_client(
    tmp_path: Path,
    *,
    clock: Callable[[], datetime] | None = None,
    raise_server_exceptions: bool = True,
    **settings: Any,
) -> Iterator[TestClient]:
    """A TestClient over a fresh app; jobs are off unless asked for; SQLite in tmp_path."""
    options: dict[str, Any] = {
        "db_url": sqlite_url(tmp_path),
        "merge_interval_s": 0,
        "decay_interval_s": 0,
    }
    options.update(settings)
    kwargs = {"clock": clock} if clock is not None else {}
    app = create_app(Settings(**options), **kwargs)
    # a loopback daemon answers loopback Host names only (DNS rebinding)
    with TestClient(
        app, base_url="http://localhost", raise_server_exceptions=raise_server_exceptions
    ) as client:
        yield client


@contextmanager
def postgres_schema(base_url: str) -> Iterator[str]:
    """A URL whose connections use a fresh schema (dropped afterwards)."""
    schema = f"t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(base_url)
    with admin.begin() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = make_url(base_url).update_query_dict({"options": f"-csearch_path={schema}"})
    try:
        yield url.render_as_string(hide_password=False)
    finally:
        with admin.begin() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


def dump(engine: Engine) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table (sorted by primary key), to compare before and after."""
    out: dict[str, list[tuple[Any, ...]]] = {}
    with engine.connect() as conn:
        for table in tables.Base.metadata.sorted_tables:
            rows = conn.execute(select(table).order_by(*table.primary_key.columns)).all()
            out[table.name] = [tuple(r) for r in rows]
    return out


def app_engine(client: TestClient) -> Engine:
    engine: Engine = client.app.state.roomrec.engine  # type: ignore[attr-defined]
    return engine


# ---- scan bodies and stored rooms ---------------------------------------------------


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
    scan = NewScan(
        robot_id=robot,
        taken_at=store.clock(),
        mode="new_room",
        hint=ABSENT,
        feature_kind="points",
        features=points,
    )
    scan_id, _ = store.receive_scan(scan)
    room_id = store.record_outcome(
        ScanOutcome(
            scan_id=scan_id,
            robot_id=robot,
            outcome="new_room",
            searched=None,
            pose=Pose2(),
            model=NewRoom(RoomModel.from_points(points, seen_at_s=seen_s)),
            robot=RobotFixed(came_from=store.robot_room_id(robot)),
        )
    )
    assert room_id is not None
    return room_id


def measured_edge(store: Store, a: int, b: int, a_from_b: Pose2) -> None:
    """An edge from room ``a`` to ``b`` whose transform the map measured (as tracking would
    have: ``a_from_b`` maps room ``b``'s frame into room ``a``'s)."""
    store.add_edge(a, b, "door")
    with store.writing() as s:
        tf = {"tx": a_from_b.x, "ty": a_from_b.y, "ttheta": a_from_b.theta}
        s.execute(
            update(tables.Edge)
            .where(tables.Edge.a == min(a, b), tables.Edge.b == max(a, b))
            .values(**tf, observations=3)
        )


# ---- drawings ------------------------------------------------------------------------


def placed_cells(group: Any) -> np.ndarray:
    """The corners ``(u, v)`` (SVG units) of the cell squares of a building room group
    (``<g class="room" transform="matrix(...)">`` of ``M x y`` paths), placed by its
    transform."""
    import re

    a, b, c, d, e, f = map(float, re.findall(r"-?[\d.e+-]+", group.get("transform", ""))[:6])
    path = "".join(p.get("d", "") for p in group.iter("{http://www.w3.org/2000/svg}path"))
    xy = np.array([[float(x), float(y)] for x, y in re.findall(r"M(-?\d+) (-?\d+)", path)])
    return np.column_stack([a * xy[:, 0] + c * xy[:, 1] + e, b * xy[:, 0] + d * xy[:, 1] + f])
