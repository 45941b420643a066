"""Honest health: /healthz is liveness, /readyz readiness; an unavailable database is 503
with Retry-After on every route; scans left pending by a stop are processed at start-up."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy.exc import OperationalError

from service import db
from service.domain import ABSENT, Hint
from service.store import NewScan, Store
from tests.support import FakeClock, body, found_room, make_client, room_points, sqlite_url

REFUSED_PG = "postgresql+psycopg://postgres@127.0.0.1:1/test"


def wait_ready(client: TestClient, timeout_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = client.get("/readyz")
        if r.status_code == 200:
            out: dict[str, Any] = r.json()
            return out
        time.sleep(0.05)
    raise AssertionError(f"not ready after {timeout_s} s: {r.json()}")


def _disk_full(*_: Any, **__: Any) -> None:
    raise OperationalError("INSERT ...", {}, Exception("database or disk is full"))


def test_readyz_is_200_once_migrated_warm_and_writable(client: TestClient) -> None:
    out = wait_ready(client)
    assert out["status"] == "ready"
    assert set(out["checks"]) == {"migrations", "kernels", "recovery", "database"}
    assert client.app.state.roomrec.workers.ready  # type: ignore[attr-defined]


def test_readyz_is_503_with_retry_after_when_a_write_fails(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    wait_ready(client)
    monkeypatch.setattr(client.app.state.roomrec.store, "check_write", _disk_full)  # type: ignore[attr-defined]
    r = client.get("/readyz")
    assert r.status_code == 503 and r.headers["retry-after"] == "5"
    assert "database or disk is full" in r.json()["detail"]
    assert client.get("/healthz").status_code == 200  # alive all the same


def test_a_full_disk_is_503_with_retry_after_not_500(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = client.app.state.roomrec.store  # type: ignore[attr-defined]
    monkeypatch.setattr(store, "receive_scan", _disk_full)
    r = client.post("/v1/scans", json=body(room_points(np.random.default_rng(0)), mode="new_room"))
    assert r.status_code == 503, r.text
    assert r.headers["retry-after"] == "5" and "disk is full" in r.json()["detail"]


def _every_route(client: TestClient) -> list[tuple[str, str]]:
    """(method, path) of every operation but the health ones, with ids filled in (from the
    app's document: ``/openapi.json`` is a viewer's route, 503 with the database)."""
    doc = client.app.openapi()  # type: ignore[attr-defined]
    out = []
    for path, ops in doc["paths"].items():
        if path in ("/healthz", "/readyz"):
            continue
        concrete = path.replace("{robot_id}", "r1")
        for name in ("room_id", "scan_id", "edge_id", "annotation_id"):
            concrete = concrete.replace("{" + name + "}", "1")
        out += [(method.upper(), concrete) for method in ops]
    return out


def test_a_refused_postgresql_gives_503_everywhere_and_readyz_503(tmp_path: Path) -> None:
    with make_client(tmp_path, db_url=REFUSED_PG, retry_after_s=7) as client:
        assert client.get("/healthz").status_code == 200
        r = client.get("/readyz")
        assert r.status_code == 503 and r.headers["retry-after"] == "7"
        assert "migrations" in r.json()["detail"]
        # /openapi.json and /docs (not in the document) need the viewer role: whether the
        # daemon is protected is in the database, so they too answer 503
        for method, path in [*_every_route(client), ("GET", "/openapi.json"), ("GET", "/docs")]:
            r = client.request(method, path, json={})
            assert r.status_code == 503, (method, path, r.text)
            assert r.headers["retry-after"] == "7" and r.json()["detail"]


def test_a_database_lost_after_the_start_gives_503_not_500(tmp_path: Path) -> None:
    with make_client(tmp_path) as client:
        state = client.app.state.roomrec  # type: ignore[attr-defined]
        state.store = Store(db.make_engine(REFUSED_PG))
        state.pipeline.store = state.store
        for method, path in _every_route(client):
            if path in ("/metrics", "/v1/admin/jobs/merge-duplicates", "/v1/admin/jobs/decay"):
                continue  # they hold the old store
            if path == "/v1/version":
                continue  # it asks nothing of the database (the build is known at start)
            r = client.request(method, path, json=body([[1.0, 2.0]] * 3, mode="new_room"))
            assert r.status_code in (503, 422), (method, path, r.text)
            if r.status_code == 503:
                assert r.headers["retry-after"] == "5"
        r = client.get("/v1/rooms")
        assert r.status_code == 503 and "unavailable" in r.json()["detail"]


def _pending(store: Store, points: np.ndarray, **fields: Any) -> int:
    scan = NewScan(
        robot_id="r1",
        taken_at=store.clock(),
        mode=fields.get("mode", "localize"),
        hint=fields.get("hint", ABSENT),
        feature_kind="points",
        features=points,
    )
    scan_id, _ = store.receive_scan(scan)
    return scan_id


def test_scans_left_pending_by_a_crash_are_processed_at_start_up(tmp_path: Path) -> None:
    clock = FakeClock()
    engine = db.make_engine(sqlite_url(tmp_path))
    db.upgrade(engine)
    store = Store(engine, clock=clock)
    rng = np.random.default_rng(3)
    gone = found_room(store, room_points(rng))
    lost = _pending(store, room_points(rng), hint=Hint.room(gone))
    first = _pending(store, room_points(rng), mode="new_room")
    store.delete_room(gone)  # the hinted room is gone by the restart: the scan fails
    engine.dispose()
    clock.advance(120)
    with make_client(tmp_path, clock=clock, recovery_grace_s=0) as client:
        wait_ready(client)
        scan = client.get(f"/v1/scans/{first}").json()
        assert scan["outcome"] == "new_room" and scan["processed_at"] is not None
        assert client.get(f"/v1/rooms/{scan['room_id']}").status_code == 200
        failed = client.get(f"/v1/scans/{lost}").json()
        assert failed["outcome"] == "failed" and failed["processed_at"] is not None
        stats = client.get("/v1/admin/stats").json()
        assert stats["scans_by_outcome"] == {"new_room": 2, "failed": 1}


def test_scans_received_just_before_the_start_wait_the_grace(tmp_path: Path) -> None:
    engine = db.make_engine(sqlite_url(tmp_path))
    db.upgrade(engine)
    scan_id = _pending(Store(engine), room_points(np.random.default_rng(4)), mode="new_room")
    engine.dispose()
    grace_s = 5.0
    started = time.monotonic()
    with make_client(tmp_path, recovery_grace_s=grace_s) as client:
        wait_ready(client)
        outcome = client.get(f"/v1/scans/{scan_id}").json()["outcome"]
        if time.monotonic() - started < grace_s - 1.0:  # a loaded machine may start slower
            assert outcome is None  # maybe in another daemon's hands: left alone
        deadline = time.monotonic() + grace_s + 10
        while client.get(f"/v1/scans/{scan_id}").json()["outcome"] is None:
            assert time.monotonic() < deadline, "the second pass did not process it"
            time.sleep(0.1)
        assert client.get(f"/v1/scans/{scan_id}").json()["outcome"] == "new_room"
