"""The dashboard's data through the API: what a scan keeps of its decision, the paged lists
(scans, robots, job runs), a room's history, and bad input answered 422 with nothing
stored. The flows that write run on SQLite and (when ROOMREC_TEST_PG_URL is set)
PostgreSQL."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from roomrec_core import Pose2
from service.store import Store
from tests.support import (
    FakeClock,
    app_engine,
    body,
    dump,
    make_client,
    measured_edge,
    separated_points,
)

pytestmark = pytest.mark.postgres


@pytest.fixture
def daemon(tmp_path: Path, db_url: str) -> Iterator[TestClient]:
    with make_client(tmp_path, db_url=db_url) as c:
        yield c


def _look_alikes(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Two rooms' features: ``b`` is ``a`` plus places 12 m away that only it has."""
    a = separated_points(rng, 40)
    return a, np.vstack([a, separated_points(rng, 15) + [0.0, 12.0]])


def _walk(client: TestClient, path: str, **params: Any) -> tuple[list[dict[str, Any]], set[int]]:
    """Every item of a paged list, and the counts its pages gave."""
    items: list[dict[str, Any]] = []
    counts: set[int] = set()
    cursor = None
    for _ in range(100):
        page = client.get(path, params={**params, **({"cursor": cursor} if cursor else {})})
        assert page.status_code == 200, page.text
        doc = page.json()
        assert set(doc) >= {"data", "count", "next_cursor"}
        items += doc["data"]
        counts.add(doc["count"])
        if (cursor := doc["next_cursor"]) is None:
            return items, counts
    raise AssertionError("the cursor never reached the end")


def test_an_ambiguous_scan_keeps_every_candidate_and_the_discriminating_places(
    daemon: TestClient,
) -> None:
    a, b = _look_alikes(np.random.default_rng(12))
    room_a = daemon.post("/v1/scans", json=body(a, mode="new_room")).json()["room_id"]
    room_b = daemon.post("/v1/scans", json=body(b, mode="new_room")).json()["room_id"]
    # the map puts room b 30 m from room a: two places (else b, which saw a and more, would
    # be a's place, answered recognized in a and handed to the merge job)
    measured_edge(Store(app_engine(daemon)), room_a, room_b, Pose2(30.0, 0.0, 0.0))
    at = Pose2(6.0, 4.0, 0.3)
    answer = daemon.post("/v1/scans", json=body(at.inverse().apply(a), robot_id="r2", hint=None))
    ans = answer.json()
    assert ans["outcome"] == "ambiguous"
    stored = daemon.get(f"/v1/scans/{ans['scan_id']}").json()
    assert [c["room_id"] for c in stored["candidates"]] == [c["room_id"] for c in ans["candidates"]]
    assert {c["room_id"] for c in stored["candidates"]} == {room_a, room_b}
    for kept in stored["candidates"]:  # the pose where the scan was taken, in either room
        p = kept["pose"]
        assert (p["x"], p["y"], p["theta"]) == pytest.approx((at.x, at.y, at.theta), abs=0.05)
        assert 0.0 < kept["matched_fraction"] <= 1.0
    assert stored["discriminating"] == ans["discriminating"] and len(stored["discriminating"]) > 0
    assert stored["latency_ms"] > 0
    listed = daemon.get("/v1/scans", params={"outcome": "ambiguous"}).json()
    assert [s["id"] for s in listed["data"]] == [ans["scan_id"]]
    assert listed["data"][0]["latency_ms"] == stored["latency_ms"]


def test_without_tracking_the_decisions_candidates_are_kept_with_their_variance(
    tmp_path: Path,
) -> None:
    a, b = _look_alikes(np.random.default_rng(12))
    with make_client(tmp_path, tracking=False) as c:
        c.post("/v1/scans", json=body(a, mode="new_room"))
        c.post("/v1/scans", json=body(b, mode="new_room"))
        ans = c.post("/v1/scans", json=body(Pose2(6.0, 4.0, 0.3).inverse().apply(a))).json()
        stored = c.get(f"/v1/scans/{ans['scan_id']}").json()
    assert len(ans["candidates"]) == 2
    assert [c["room_id"] for c in stored["candidates"]] == [c["room_id"] for c in ans["candidates"]]
    assert all(c["variance"] is not None and c["variance"] >= 0 for c in stored["candidates"])
    assert stored["discriminating"] == ans["discriminating"]


def test_a_new_room_keeps_no_candidates_and_a_query_is_not_stored(client: TestClient) -> None:
    pts = separated_points(np.random.default_rng(2), 30)
    first = client.post("/v1/scans", json=body(pts, mode="new_room")).json()
    assert client.get(f"/v1/scans/{first['scan_id']}").json()["candidates"] == []
    query = client.post("/v1/scans", json=body(pts, mode="query")).json()
    assert query["scan_id"] is None  # nothing to keep it with
    assert client.get("/v1/scans").json()["count"] == 1


def test_the_scans_list_walks_every_scan_once_with_filters_combined(
    tmp_path: Path, clock: FakeClock
) -> None:
    rng = np.random.default_rng(5)
    rooms = [separated_points(rng, 30) + [40.0 * i, 0.0] for i in range(2)]
    with make_client(tmp_path, clock=clock) as c:
        sent = []
        for i in range(14):
            robot = f"r{i % 3}"
            pts = rooms[i % 2] if i < 2 else Pose2(0.2, 0.1, 0.05).inverse().apply(rooms[i % 2])
            mode = "new_room" if i < 2 else "localize"
            hint = {"room_id": 1 + i % 2} if i >= 2 else None
            ans = c.post("/v1/scans", json=body(pts, robot_id=robot, mode=mode, hint=hint)).json()
            sent.append((ans["scan_id"], robot, ans["outcome"], ans["room_id"], clock()))
            clock.advance(30)
        everything, counts = _walk(c, "/v1/scans", limit=4)
        assert [s["id"] for s in everything] == sorted((s[0] for s in sent), reverse=True)
        assert counts == {14}
        assert all("points" not in s and s["n_points"] == 30 for s in everything)
        since, until = sent[3][4].isoformat(), sent[11][4].isoformat()
        picked, counts = _walk(
            c, "/v1/scans", robot_id="r1", room_id=2, since=since, until=until, limit=1
        )
        expected = [
            s[0]
            for s in reversed(sent)
            if s[1] == "r1" and s[3] == 2 and sent[3][4] <= s[4] < sent[11][4]
        ]
        assert expected and [s["id"] for s in picked] == expected and counts == {len(expected)}
        robots, counts = _walk(c, "/v1/robots", limit=2)
        assert [r["robot_id"] for r in robots] == ["r0", "r1", "r2"] and counts == {3}
        last = {r: max(s[0] for s in sent if s[1] == r) for r in ("r0", "r1", "r2")}
        assert {r["robot_id"]: r["last_scan_id"] for r in robots} == last
        assert all(r["last_taken_at"] is not None for r in robots)


@pytest.mark.parametrize(
    ("path", "params", "says"),
    [
        ("/v1/scans", {"cursor": "nonsense"}, "cursor"),
        ("/v1/scans", {"limit": 0}, "limit"),
        ("/v1/scans", {"limit": 501}, "limit"),
        ("/v1/scans", {"outcome": "great"}, "outcome"),
        ("/v1/scans", {"room_id": 2**31}, "room_id"),
        ("/v1/scans", {"since": "2026-01-05T08:00:00"}, "since"),  # no zone
        ("/v1/scans", {"since": "2026-01-05T09:00:00Z", "until": "2026-01-05T08:00:00Z"}, "until"),
        ("/v1/scans", {"until": "9999-12-31T23:59:59-23:59"}, "9999"),
        ("/v1/robots", {"cursor": "WyJzY2FucyIsMl0"}, "cursor"),  # a cursor of the scans list
        ("/v1/admin/jobs", {"job": "sweep"}, "job"),
        ("/v1/admin/jobs", {"cursor": "x" * 401}, "cursor"),
        ("/v1/rooms/1/history", {"limit": -1}, "limit"),
        ("/v1/rooms/1/history", {"cursor": "WyJzY2FucyIsMl0"}, "cursor"),
    ],
)
def test_bad_list_input_is_answered_422_saying_what_to_fix_and_stores_nothing(
    client: TestClient, path: str, params: dict[str, Any], says: str
) -> None:
    client.post(
        "/v1/scans", json=body(separated_points(np.random.default_rng(3), 30), mode="new_room")
    )
    before = dump(app_engine(client))
    r = client.get(path, params=params)
    assert r.status_code == 422, r.text
    assert says in r.json()["detail"]
    assert dump(app_engine(client)) == before


def test_an_unknown_rooms_history_is_404(client: TestClient) -> None:
    r = client.get("/v1/rooms/7/history")
    assert r.status_code == 404 and "GET /v1/rooms" in r.json()["detail"]


def test_a_rooms_history_shows_its_scans_its_merge_and_decay(
    tmp_path: Path, db_url: str, clock: FakeClock
) -> None:
    rng = np.random.default_rng(21)
    pts = separated_points(rng, 50)
    tf = Pose2(1.0, 0.5, 0.7)
    settings = {"weighting_scheme": "time_decay", "half_life_s": 3600.0}
    with make_client(tmp_path, db_url=db_url, clock=clock, **settings) as c:
        room = c.post("/v1/scans", json=body(pts, mode="new_room")).json()
        seen = c.post("/v1/scans", json=body(Pose2(0.3, 0.2, 0.1).inverse().apply(pts[3:]))).json()
        assert seen["outcome"] == "recognized" and seen["room_id"] == room["room_id"]
        dup = c.post("/v1/scans", json=body(tf.inverse().apply(pts[5:]), mode="new_room")).json()
        clock.advance(60)
        assert c.post("/v1/admin/jobs/merge-duplicates").json()["merged"] == 1
        clock.advance(3 * 3600)  # three half-lives: the points seen once fall below 0.3
        decayed = c.post("/v1/admin/jobs/decay").json()
        merge = c.get("/v1/admin/merges").json()["data"][0]
        survivor, absorbed = merge["survivor"], merge["absorbed"]
        assert {survivor, absorbed} == {room["room_id"], dup["room_id"]}
        h = c.get(f"/v1/rooms/{survivor}/history").json()
        gone = c.get(f"/v1/rooms/{absorbed}/history").json()
        runs = c.get("/v1/admin/jobs").json()
        now = c.get(f"/v1/rooms/{survivor}").json()
    causes = [v["cause"] for v in h["data"]]
    assert causes[:2] == ["decay", "merge"] and causes[-2:] == ["scan", "founded"]
    assert h["data"][-1]["scan_ids"] == [room["scan_id"]]
    assert h["data"][-2]["scan_ids"] == [seen["scan_id"]]
    assert h["data"][1]["other_room_id"] == absorbed
    assert h["data"][0]["pruned_points"] == decayed["pruned_points"] > 0
    assert h["data"][0]["version"] == now["version"] and h["data"][0]["n_points"] == now["n_points"]
    assert [(m["survivor"], m["absorbed"]) for m in h["merges"]] == [(survivor, absorbed)]
    assert gone["merged_into"] == survivor and gone["absorbed_by"]["survivor"] == survivor
    assert [v["cause"] for v in gone["data"]] == ["merged_into", "founded"]
    assert [(r["job"], r["status"]) for r in runs["data"]] == [
        ("decay", "ok"),
        ("merge-duplicates", "ok"),
    ]
    assert runs["data"][0]["detail"]["pruned_points"] == decayed["pruned_points"]
    assert all(r["duration_s"] >= 0 for r in runs["data"])
