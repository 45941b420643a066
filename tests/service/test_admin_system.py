"""Admin endpoints, health, metrics and the dashboard."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient

from tests.support import body, make_client, room_points


def test_admin_endpoints_are_open_by_default(client: TestClient) -> None:
    assert client.get("/v1/admin/stats").status_code == 200
    assert client.get("/v1/admin/merges").json() == {"data": [], "count": 0}
    decay = client.post("/v1/admin/jobs/decay").json()
    assert decay == {"rooms": 0, "pruned_points": 0, "ran": True}


def test_admin_endpoints_need_the_token_when_set(tmp_path: Path) -> None:
    with make_client(tmp_path, admin_token="tok") as c:
        for method, path in (
            ("GET", "/v1/admin/stats"),
            ("POST", "/v1/admin/jobs/decay"),
            ("GET", "/v1/admin/merges"),
        ):
            r = c.request(method, path)
            assert r.status_code == 401 and "Bearer" in r.json()["detail"]
            r = c.request(method, path, headers={"Authorization": "Bearer wrong"})
            assert r.status_code == 401 and "not valid" in r.json()["detail"]
            r = c.request(method, path, headers={"Authorization": "Bearer tok"})
            assert r.status_code == 200
        assert c.get("/v1/rooms").status_code == 401  # a protected daemon: everything but health


def test_stats_count_what_is_stored(client: TestClient) -> None:
    for seed in (1, 2):
        client.post(
            "/v1/scans", json=body(room_points(np.random.default_rng(seed)), mode="new_room")
        )
    client.post("/v1/admin/jobs/decay")
    stats = client.get("/v1/admin/stats").json()
    assert stats["rooms"] == 2 and stats["scans"] == 2 and stats["robots"] == 1
    assert stats["scans_by_outcome"] == {"new_room": 2}
    assert stats["edges"] == 1 and stats["merges"] == 0
    assert stats["last_job_runs"]["decay"]["status"] == "ok"


def test_healthz_is_liveness_and_does_not_ask_the_database(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    client.app.state.roomrec.store.ping = _fail  # type: ignore[attr-defined]
    assert client.get("/healthz").status_code == 200


def _fail() -> None:
    raise OSError("disk gone")


def test_metrics_count_scans_rooms_and_jobs_per_app(tmp_path: Path) -> None:
    with make_client(tmp_path / "a") as a, make_client(tmp_path / "b") as b:
        a.post("/v1/scans", json=body(room_points(np.random.default_rng(1)), mode="new_room"))
        a.post("/v1/admin/jobs/decay")
        text = a.get("/metrics").text
        assert 'roomrec_scans_total{mode="new_room",outcome="new_room"} 1.0' in text
        assert "roomrec_rooms 1.0" in text
        assert 'roomrec_job_runs_total{job="decay",status="ok"} 1.0' in text
        assert "roomrec_recognition_seconds_bucket" in text
        other = b.get("/metrics").text  # its own registry: nothing of app a
        assert "roomrec_rooms 0.0" in other
        assert 'outcome="new_room"' not in other


def test_dashboard_shows_rooms_drawn_and_linked_and_the_latest_scans(client: TestClient) -> None:
    out = client.post(
        "/v1/scans", json=body(room_points(np.random.default_rng(1)), mode="new_room")
    ).json()
    page = client.get("/dashboard")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert f'<g class="room" data-room="{out["room_id"]}" ' in page.text  # drawn in the building
    assert f'href="/dashboard/rooms/{out["room_id"]}"' in page.text
    assert f'href="/dashboard/scans/{out["scan_id"]}"' in page.text


def _wait_for(predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_scheduled_jobs_run_and_a_failing_one_does_not_kill_the_daemon(tmp_path: Path) -> None:
    with make_client(tmp_path, decay_interval_s=0.1) as c:
        state = c.app.state.roomrec  # type: ignore[attr-defined]
        _wait_for(lambda: "decay" in c.get("/v1/admin/stats").json()["last_job_runs"])
        assert c.get("/v1/admin/stats").json()["last_job_runs"]["decay"]["status"] == "ok"

        def broken() -> dict[str, int]:
            raise RuntimeError("disk full")

        state.jobs.decay_and_prune = broken
        _wait_for(
            lambda: c.get("/v1/admin/stats").json()["last_job_runs"]["decay"]["status"] == "failed"
        )
        runs = c.get("/v1/admin/stats").json()["last_job_runs"]["decay"]
        assert "disk full" in runs["detail"]["error"]
        assert c.get("/healthz").status_code == 200
        assert 'roomrec_job_runs_total{job="decay",status="failed"}' in c.get("/metrics").text
        del state.jobs.decay_and_prune  # back to the real job: the next run succeeds again
        _wait_for(
            lambda: c.get("/v1/admin/stats").json()["last_job_runs"]["decay"]["status"] == "ok"
        )
