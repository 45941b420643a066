"""The dashboard's building page over a large world: ``GET /dashboard`` with 1,000 rooms and
50,000 scans in the database (issue 12: under 1 s).

The database (SQLite in a temp dir) is built directly through the store, as the pipeline
would write it, without recognizing anything: 1,000 rooms of about 150 points each, founded
along a 40 x 25 grid of a building with the transform from the previous room measured (so
the layout has one connected building to place), one recognized scan for each of 20 robots,
and 48,980 more recognized scans spread over the rooms, copies of those rows inserted in bulk
through the store's engine. Then a real daemon (child process) serves it; measured: the first
load (the models read from the database), and the median of the next ones (the daemon's
model cache warm), as a browser gets them over HTTP.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from datetime import timedelta
from pathlib import Path

import httpx
import numpy as np
from sqlalchemy import Engine, func, insert, select, text

from roomrec_core import Pose2, RoomModel
from roomrec_core.tracking import EdgeTransform
from roomrec_eval.launch import daemon_process
from service import db
from service.domain import ABSENT
from service.store import (
    MatchRecord,
    NewRoom,
    NewScan,
    RobotFixed,
    ScanOutcome,
    Store,
    tables,
)

SEED = 12
N_ROOMS = 1000
N_SCANS = 50_000
GRID_COLUMNS = 40
ROOM_SPACING_M = 8.0
POINTS_PER_ROOM = 150
ROBOTS = 20
LOADS = 7
TARGET_S = 1.0


def _room_points(rng: np.random.Generator) -> np.ndarray:
    """An office's walls and furniture: points on a 7 x 6 m outline and a few inside."""
    t = rng.uniform(0.0, 26.0, POINTS_PER_ROOM - 30)
    walls = np.where(
        (t < 7)[:, None],
        np.column_stack([t, np.zeros_like(t)]),
        np.where(
            (t < 13)[:, None],
            np.column_stack([np.full_like(t, 7.0), t - 7]),
            np.where(
                (t < 20)[:, None],
                np.column_stack([27 - t, np.full_like(t, 6.0)]),
                np.column_stack([np.zeros_like(t), 26 - t]),
            ),
        ),
    )
    inside = rng.uniform([1.0, 1.0], [6.0, 5.0], size=(30, 2))
    return np.vstack([walls, inside]) + rng.normal(0.0, 0.02, size=(POINTS_PER_ROOM, 2))


def _scan(store: Store, robot: str, points: np.ndarray, at_s: float) -> int:
    taken = store.clock() - timedelta(seconds=at_s)
    scan_id, _ = store.receive_scan(NewScan(robot, taken, "localize", ABSENT, "points", points))
    return scan_id


def _copy_scans(engine: Engine, templates: list[int], n: int, rng: np.random.Generator) -> None:
    """Insert ``n`` scans, each a copy of one of the ``templates`` rows with another room,
    pose and time."""
    scans = tables.Scan.__table__
    with engine.begin() as conn:
        rows = [
            dict(r._mapping) for r in conn.execute(select(scans).where(scans.c.id.in_(templates)))
        ]
        top = conn.execute(select(func.max(scans.c.id))).scalar_one()
        batch = []
        for k in range(n):
            row = dict(rows[k % len(rows)])
            back = timedelta(seconds=float(n - k) * 0.5)
            x, y, theta = rng.uniform([1, 1, -3], [6, 5, 3])
            row.update(
                id=top + 1 + k,
                room_id=int(rng.integers(1, N_ROOMS + 1)),
                pose_x=x,
                pose_y=y,
                pose_theta=theta,
                taken_at=row["taken_at"] - back,
                received_at=row["received_at"] - back,
                processed_at=row["processed_at"] - back,
            )
            batch.append(row)
            if len(batch) == 5000:
                conn.execute(insert(scans), batch)
                batch = []
        if batch:
            conn.execute(insert(scans), batch)


def build(db_path: Path, rng: np.random.Generator) -> None:
    """The world, written through the store."""
    engine = db.make_engine(f"sqlite:///{db_path}", synchronous="OFF")
    db.upgrade(engine)
    store = Store(engine)
    points = _room_points(rng)
    model = RoomModel.from_points(points)
    previous: tuple[int, Pose2] | None = None
    for i in range(N_ROOMS):
        where = Pose2(
            ROOM_SPACING_M * (i % GRID_COLUMNS),
            ROOM_SPACING_M * (i // GRID_COLUMNS),
            float(rng.normal(0.0, 0.02)),
        )
        scan_id = _scan(store, "builder", points, at_s=N_ROOMS - i)
        edge = None
        if previous is not None:
            edge = EdgeTransform(previous[0], -1, previous[1].inverse() @ where)
        room_id = store.record_outcome(
            ScanOutcome(
                scan_id,
                "builder",
                "new_room",
                None,
                pose=Pose2(),
                model=NewRoom(model),
                robot=RobotFixed(),
                edge=edge,
            )
        )
        assert room_id is not None
        previous = (room_id, where)
    room_ids = np.arange(1, N_ROOMS + 1)
    match = MatchRecord(0.92, 120, 130, 0.004)
    # one recognized scan per robot through the store, as the pipeline writes it ...
    templates = []
    for k in range(ROBOTS):
        robot = f"robot-{k:02d}"
        room_id = int(rng.choice(room_ids))
        pose = Pose2(*rng.uniform([1, 1, -3], [6, 5, 3]))
        scan_id = _scan(store, robot, points[:120], at_s=(N_SCANS - k) * 0.5)
        store.record_outcome(
            ScanOutcome(
                scan_id,
                robot,
                "recognized",
                "hint",
                room_id=room_id,
                pose=pose,
                match=match,
                robot=RobotFixed(),
            )
        )
        templates.append(scan_id)
    # ... and the rest as copies of those rows (other rooms, poses and times), inserted in
    # bulk: 49,000 single transactions would take many minutes, and the page reads the
    # table, not how it was filled
    _copy_scans(engine, templates, N_SCANS - N_ROOMS - ROBOTS, rng)
    with engine.begin() as conn:
        counts = conn.execute(
            text("SELECT (SELECT count(*) FROM rooms), (SELECT count(*) FROM scans)")
        ).one()
    engine.dispose()
    assert tuple(counts) == (N_ROOMS, N_SCANS), counts


def main() -> None:
    rng = np.random.default_rng(SEED)
    with tempfile.TemporaryDirectory(prefix="roomrec-bench-dashboard-") as tmp:
        db_path = Path(tmp) / "dashboard.db"
        t0 = time.perf_counter()
        build(db_path, rng)
        print(
            f"built {N_ROOMS} rooms and {N_SCANS} scans through the store in "
            f"{time.perf_counter() - t0:.0f} s ({db_path.stat().st_size / 2**20:.0f} MiB)",
            flush=True,
        )
        log_path = Path(tmp) / "daemon.log"
        with daemon_process(db_path=db_path, log_path=log_path, startup_timeout_s=300) as daemon:
            first, unchanged, changed, page = _loads(daemon.base_url)
        rooms_drawn = page.count('<g class="room"')
        verdict = "OK" if max(unchanged, changed) < TARGET_S else "OVER"
        print(
            f"GET /dashboard: first {first:.2f} s (every model read, every room drawn); "
            f"median of {LOADS} loads of an unchanged world {unchanged:.2f} s, of {LOADS} loads "
            f"each after a room changed {changed:.2f} s (target < {TARGET_S:.0f} s: {verdict}); "
            f"{rooms_drawn} rooms drawn, {len(page) / 2**20:.1f} MiB",
            flush=True,
        )


def _loads(base_url: str) -> tuple[float, float, float, str]:
    """The first load, the median of loads of an unchanged world, and of loads each after
    one room changed (renamed: the picture is drawn again, the other rooms' cells are not)."""
    with httpx.Client(base_url=base_url, timeout=120.0) as client:

        def load() -> tuple[float, str]:
            t = time.perf_counter()
            page = client.get("/dashboard")
            assert page.status_code == 200, page.text[:300]
            return time.perf_counter() - t, page.text

        first, page = load()
        unchanged = [load()[0] for _ in range(LOADS)]
        changed = []
        for k in range(LOADS):
            client.patch(f"/v1/rooms/{k + 1}", json={"name": f"office {k}"}).raise_for_status()
            changed.append(load()[0])
    return first, statistics.median(unchanged), statistics.median(changed), page


if __name__ == "__main__":
    main()
