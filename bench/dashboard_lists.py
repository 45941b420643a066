"""The dashboard's lists on a large database: ``GET /v1/scans`` (filtered, paged),
``GET /v1/robots``, ``GET /v1/admin/jobs`` and ``GET /v1/rooms/{id}/history`` over real
HTTP.

A SQLite file is migrated and filled directly (1,000 rooms, 50,000 scans of 20 robots with
every outcome, 120 points each as a real scan has, a report with each, a version row per
scan merged, 500 job runs), then a real uvicorn daemon serves it. Each query is asked
``REPEAT`` times; the medians and 95th percentiles of the answer's latency at the client
are printed, and the daemon's CPU time per answer (from ``/proc``: what the query and the
answer cost, whatever else loads the machine). Target (issue 12): every page p95 < 50 ms.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from sqlalchemy import insert

from bench.service import cpu_seconds
from roomrec_eval.launch import daemon_process
from service import db
from service.store import tables as t
from service.store.codecs import pack

SEED = 20270210
N_ROOMS = 1000
N_SCANS = 50_000
N_ROBOTS = 20
N_JOB_RUNS = 500
POINTS_PER_SCAN = 120
REPEAT = 30
TARGET_P95_MS = 50.0
T0 = datetime(2027, 2, 1, tzinfo=UTC)
OUTCOMES = ("recognized",) * 7 + ("ambiguous", "unrecognized", "new_room")


def _rooms(rng: np.random.Generator) -> list[dict[str, Any]]:
    rows = []
    for i in range(N_ROOMS):
        n = 200
        rows.append(
            {
                "id": i + 1,
                "version": 1 + N_SCANS // N_ROOMS,
                "origin_scan_id": None,
                "n_points": n,
                "uses": 1,
                "cell_size_m": 0.3048,
                "points_xy": pack(rng.uniform(0, 10, (n, 2))),
                "weights": pack(np.ones(n)),
                "last_seen_s": pack(np.zeros(n)),
                "sightings": pack(np.ones(n)),
                "created_at": T0,
                "updated_at": T0,
            }
        )
    return rows


def _scan(i: int, rng: np.random.Generator, features: bytes) -> dict[str, Any]:
    outcome = OUTCOMES[int(rng.integers(len(OUTCOMES)))]
    placed = outcome in ("recognized", "new_room")
    at = T0 + timedelta(seconds=2 * i)
    candidates = [
        {"room_id": int(rng.integers(1, N_ROOMS + 1)), "pose": [1.0, 2.0, 0.3]}
        | {"matched_fraction": 0.8, "variance": 0.01}
        for _ in range(2 if outcome == "ambiguous" else 1)
    ]
    return {
        "robot_id": f"robot-{i % N_ROBOTS:02d}",
        "taken_at": at,
        "received_at": at,
        "processed_at": at,
        "mode": "localize",
        "hint": "absent",
        "feature_kind": "points",
        "n_features": POINTS_PER_SCAN,
        "features": features,
        "outcome": outcome,
        "searched": "hint",
        "room_id": int(rng.integers(1, N_ROOMS + 1)) if placed else None,
        "pose_x": 1.0 if placed else None,
        "pose_y": 2.0 if placed else None,
        "pose_theta": 0.3 if placed else None,
        "matched_fraction": 0.8 if placed else None,
        "variance": 0.01 if placed else None,
        "candidates": json.dumps(candidates),
        "discriminating": pack(np.zeros((4 if outcome == "ambiguous" else 0, 2))),
        "latency_ms": float(rng.uniform(5, 40)),
    }


def fill(path: Path, rng: np.random.Generator) -> None:
    """Migrate a SQLite file and fill it (one transaction per table)."""
    engine = db.make_engine(f"sqlite:///{path}")
    db.upgrade(engine)
    features = pack(rng.uniform(-8, 8, (POINTS_PER_SCAN, 2)))
    with engine.begin() as conn:
        conn.execute(insert(t.Room), _rooms(rng))
        scans = [_scan(i, rng, features) for i in range(N_SCANS)]
        for start in range(0, N_SCANS, 5000):
            conn.execute(insert(t.Scan), scans[start : start + 5000])
        versions = [
            {
                "room_id": s["room_id"],
                "version": 2,
                "at": s["taken_at"],
                "cause": "scan",
                "n_points": 200,
                "total_weight": 200.0,
                "scan_ids": json.dumps([i + 1]),
            }
            for i, s in enumerate(scans)
            if s["room_id"] is not None
        ]
        conn.execute(insert(t.RoomVersion), versions)
        conn.execute(
            insert(t.Robot),
            [
                {
                    "robot_id": f"robot-{r:02d}",
                    "room_id": 1 + r,
                    "pose_x": 1.0,
                    "pose_y": 1.0,
                    "pose_theta": 0.0,
                    "last_scan_id": N_SCANS - N_ROBOTS + r + 1,
                    "updated_at": T0,
                }
                for r in range(N_ROBOTS)
            ],
        )
        conn.execute(
            insert(t.JobRun),
            [
                {
                    "job": ("decay", "merge-duplicates")[j % 2],
                    "holder": "bench:1:x",
                    "trigger": "schedule",
                    "status": "ok",
                    "detail": "{}",
                    "started_at": T0 + timedelta(hours=j),
                    "finished_at": T0 + timedelta(hours=j, seconds=3),
                }
                for j in range(N_JOB_RUNS)
            ],
        )
    engine.dispose()


def _time(
    client: httpx.Client, pid: int, path: str, params: dict[str, Any]
) -> tuple[float, float, float, int]:
    """(p50 ms, p95 ms, daemon CPU ms per ask, count answered) of ``REPEAT`` asks."""
    times = []
    count = 0
    cpu0 = cpu_seconds(pid) or 0.0
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        r = client.get(path, params=params)
        times.append((time.perf_counter() - t0) * 1000.0)
        r.raise_for_status()
        count = int(r.json().get("count", 0))
    cpu_ms = ((cpu_seconds(pid) or 0.0) - cpu0) * 1000.0 / REPEAT
    return float(np.percentile(times, 50)), float(np.percentile(times, 95)), cpu_ms, count


def queries(client: httpx.Client) -> list[tuple[str, str, dict[str, Any]]]:
    """(label, path, params) of what the dashboard asks; a deep cursor from a walk."""
    deep = None
    for _ in range(80):  # 80 pages of 500: 40,000 scans in
        page = client.get("/v1/scans", params={"limit": 500, **({"cursor": deep} if deep else {})})
        deep = page.json()["next_cursor"]
    mid = (T0 + timedelta(seconds=N_SCANS)).isoformat()
    late = (T0 + timedelta(seconds=N_SCANS + 3600)).isoformat()
    return [
        ("GET /healthz (the floor)", "/healthz", {}),
        ("scans, first page", "/v1/scans", {}),
        ("scans, 500 a page", "/v1/scans", {"limit": 500}),
        ("scans, page after 40,000", "/v1/scans", {"cursor": deep}),
        ("scans of one robot", "/v1/scans", {"robot_id": "robot-07"}),
        ("scans ambiguous", "/v1/scans", {"outcome": "ambiguous"}),
        ("scans of one room", "/v1/scans", {"room_id": 500}),
        ("scans in one hour", "/v1/scans", {"since": mid, "until": late}),
        (
            "scans robot+outcome+hour",
            "/v1/scans",
            {"robot_id": "robot-03", "outcome": "recognized", "since": mid, "until": late},
        ),
        ("robots", "/v1/robots", {}),
        ("job runs (decay)", "/v1/admin/jobs", {"job": "decay"}),
        ("room history", "/v1/rooms/500/history", {}),
    ]


def main() -> None:
    rng = np.random.default_rng(SEED)
    with tempfile.TemporaryDirectory(prefix="roomrec-bench-") as tmp:
        path = Path(tmp) / "lists.db"
        t0 = time.perf_counter()
        fill(path, rng)
        size_mb = path.stat().st_size / 1e6
        print(
            f"filled {N_ROOMS} rooms, {N_SCANS} scans ({POINTS_PER_SCAN} points each), "
            f"{N_ROBOTS} robots, {N_JOB_RUNS} job runs: {size_mb:.0f} MB SQLite in "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
        with daemon_process(db_path=path, log_path=Path(tmp) / "daemon.log") as d:
            with httpx.Client(base_url=d.base_url, timeout=30.0) as client:
                worst = 0.0
                for label, url, params in queries(client):
                    p50, p95, cpu_ms, count = _time(client, d.process.pid, url, params)
                    worst = max(worst, p95)
                    print(
                        f"{label:28s} p50 {p50:6.1f} ms, p95 {p95:6.1f} ms, daemon CPU "
                        f"{cpu_ms:5.1f} ms (count {count})",
                        flush=True,
                    )
        ok = "ok" if worst < TARGET_P95_MS else "MISSED"
        print(f"worst p95 {worst:.1f} ms (target < {TARGET_P95_MS:.0f} ms: {ok})", flush=True)
        print(f"machine load average (1, 5, 15 min): {os.getloadavg()}", flush=True)


if __name__ == "__main__":
    main()
