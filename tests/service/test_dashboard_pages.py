"""The dashboard's pages in-process: what each shows, paging, bad input (the browser tests in
tests/e2e drive the same pages in Chromium)."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fastapi.testclient import TestClient

from roomrec_core import Pose2, RoomModel
from roomrec_core.grid import occupied_cells
from service.domain import LOST
from service.store import CandidateRecord, NewScan, ScanOutcome, ScanReport, Store
from tests.support import body, placed_cells, room_points, seen_from

SVG = "{http://www.w3.org/2000/svg}"


def _store(client: TestClient) -> Store:
    return client.app.state.roomrec.store  # type: ignore[attr-defined,no-any-return]


def _svgs(html: str) -> list[ET.Element]:
    return [ET.fromstring(m) for m in re.findall(r"<svg .*?</svg>", html, flags=re.S)]


def _room_with_a_revisit(client: TestClient) -> tuple[dict, dict, np.ndarray]:
    pts = room_points(np.random.default_rng(4))
    first = client.post("/v1/scans", json=body(pts, mode="new_room")).json()
    again = client.post("/v1/scans", json=body(seen_from(pts, Pose2(1.0, 0.5, 0.3)))).json()
    assert again["outcome"] == "recognized", again
    return first, again, pts


def test_the_building_draws_every_room_and_robot_and_lists_them(client: TestClient) -> None:
    rng = np.random.default_rng(2)
    for robot in ("r1", "r2", "r3"):
        client.post(
            "/v1/scans", json={**body(room_points(rng), mode="new_room"), "robot_id": robot}
        )
    page = client.get("/dashboard")
    assert page.status_code == 200
    (building,) = [s for s in _svgs(page.text) if s.get("class") == "building"]
    drawn = {g.get("data-room") for g in building.iter(f"{SVG}g") if g.get("class") == "room"}
    assert drawn == {"1", "2", "3"}
    spots = {
        g.get("data-robot") for g in building.iter(f"{SVG}g") if g.get("class") == "robot-spot"
    }
    assert spots == {"r1", "r2", "r3"}
    for robot in ("r1", "r2", "r3"):
        assert f'<tr data-robot="{robot}">' in page.text
    assert "Database:" in page.text and "KiB" in page.text


def test_rooms_related_by_a_measured_edge_are_drawn_in_one_frame(client: TestClient) -> None:
    """Two rooms and a measured edge: room 2's cells are drawn where the edge's transform
    puts them in room 1's frame (room 1 is at the identity)."""
    store = _store(client)
    pts = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    for _ in range(2):
        client.post("/v1/scans", json={**body(pts.tolist(), mode="new_room"), "robot_id": "x"})
    edge = client.post("/v1/map/edges", json={"a": 1, "b": 2, "kind": "door"}).json()
    a_from_b = Pose2(10.0, 0.0, math.pi / 2)
    _set_transform(store, edge["id"], a_from_b)
    page = client.get("/dashboard").text
    (building,) = [s for s in _svgs(page) if s.get("class") == "building"]
    corners = {
        g.get("data-room"): placed_cells(g)
        for g in building.iter(f"{SVG}g")
        if g.get("class") == "room"
    }
    # SVG units are centimetres, y down. Each cell is drawn from its lower-left corner in
    # its room's frame (point - half a cell), placed by building_from_room: room 1 at the
    # identity, room 2 at a_from_b (turned a quarter)
    half = 0.3048 / 2
    span_1 = np.ptp(corners["1"], axis=0) / 100.0
    span_2 = np.ptp(corners["2"], axis=0) / 100.0
    np.testing.assert_allclose(span_1, [4.0, 3.0], atol=0.02)
    np.testing.assert_allclose(span_2, [3.0, 4.0], atol=0.02)
    one, two = pts - half, a_from_b.apply(pts - half)
    offset = (corners["2"].min(axis=0) - corners["1"].min(axis=0)) / 100.0
    want = [two[:, 0].min() - one[:, 0].min(), -(two[:, 1].max() - one[:, 1].max())]
    np.testing.assert_allclose(offset, want, atol=0.02)
    assert re.search(r"in 1\s+connected part\b", page)


def _set_transform(store: Store, edge_id: int, a_from_b: Pose2) -> None:
    from sqlalchemy import update

    from service.store import tables

    with store.engine.begin() as conn:
        conn.execute(
            update(tables.Edge)
            .where(tables.Edge.id == edge_id)
            .values(tx=a_from_b.x, ty=a_from_b.y, ttheta=a_from_b.theta, observations=3)
        )


def test_a_scans_page_shows_its_overlay_with_the_recognitions_share(client: TestClient) -> None:
    _, again, _ = _room_with_a_revisit(client)
    page = client.get(f"/dashboard/scans/{again['scan_id']}")
    assert page.status_code == 200
    (overlay,) = [s for s in _svgs(page.text) if s.get("class") == "overlay"]
    circles = [c.get("class") for c in overlay.iter(f"{SVG}circle")]
    matched, unmatched = circles.count("matched"), circles.count("unmatched")
    scan = client.get(f"/v1/scans/{again['scan_id']}").json()
    assert matched + unmatched == scan["match"]["data_points"]
    share = scan["match"]["matched_fraction"]
    assert f"{100 * share:.1f} %" in page.text
    assert "robot" in "".join(p.get("class") or "" for p in overlay.iter(f"{SVG}path"))


def test_an_ambiguous_scan_shows_each_candidate_and_the_discriminating_places(
    client: TestClient,
) -> None:
    first, _, pts = _room_with_a_revisit(client)
    other = client.post("/v1/scans", json=body(pts + [20.0, 0.0], mode="new_room")).json()
    store = _store(client)
    seen = seen_from(pts, Pose2(1.0, 0.5, 0.3))
    scan_id, _ = store.receive_scan(NewScan("r1", store.clock(), "localize", LOST, "points", seen))
    report = ScanReport(
        candidates=(
            CandidateRecord(first["room_id"], Pose2(1.0, 0.5, 0.3), 0.9, 0.01),
            CandidateRecord(other["room_id"], Pose2(21.0, 0.5, 0.3), 0.85, None),
        ),
        discriminating=np.array([[0.5, 0.5], [2.0, 1.0], [3.0, -1.0]]),
        latency_ms=12.4,
    )
    store.record_outcome(
        ScanOutcome(scan_id, "r1", "ambiguous", "all", room_id=None, report=report)
    )
    page = client.get(f"/dashboard/scans/{scan_id}").text
    overlays = [s for s in _svgs(page) if s.get("class") == "overlay"]
    assert len(overlays) == 2
    for svg in overlays:
        places = [p for p in svg.iter(f"{SVG}path") if p.get("class") == "discriminating"]
        assert len(places) == 3
        kinds = [c.get("class") for c in svg.iter(f"{SVG}circle")]
        assert kinds.count("matched") + kinds.count("unmatched") == len(occupied_cells(seen))
    # both candidates are the same place seen right: every cell matched in each
    assert "<td>100.0 %</td></tr>" in page
    assert page.count('class="overlay-figure"') == 2
    assert "<th>latency</th><td>12 ms</td>" in page
    assert f'data-room="{other["room_id"]}"' in page and "fit about equally well" in page


def test_a_merged_rooms_page_shows_the_merge_both_ways(client: TestClient) -> None:
    store = _store(client)
    pts = occupied_cells(room_points(np.random.default_rng(5), n=80))
    survivor, absorbed = (store.get_room(r) for r in _two_rooms(client, pts))
    tf = Pose2(0.5, -0.25, 0.1)
    store.apply_merge(
        survivor=survivor,
        absorbed=absorbed,
        survivor_from_absorbed=tf,
        merged=RoomModel.from_points(pts),
    )
    page = client.get(f"/dashboard/rooms/{survivor.room_id}").text
    assert f'href="/dashboard/rooms/{absorbed.room_id}">room {absorbed.room_id}</a>' in page
    assert "0.50 m, -0.25 m, 5.7°" in page  # the transform, in the merges table
    assert "merge" in page and 'class="history"' in page
    gone = client.get(f"/dashboard/rooms/{absorbed.room_id}").text
    assert f'Merged into <a href="/dashboard/rooms/{survivor.room_id}"' in gone


def _two_rooms(client: TestClient, pts: np.ndarray) -> tuple[int, int]:
    ids = []
    for robot in ("a", "b"):
        out = client.post("/v1/scans", json={**body(pts, mode="new_room"), "robot_id": robot})
        ids.append(out.json()["room_id"])
    return ids[0], ids[1]


def test_the_scans_list_filters_and_pages_with_the_cursor(client: TestClient) -> None:
    rng = np.random.default_rng(6)
    for robot in ("r1", "r2", "r1", "r1", "r2"):
        client.post(
            "/v1/scans", json={**body(room_points(rng), mode="new_room"), "robot_id": robot}
        )
    first = client.get("/dashboard/scans?robot_id=r1&outcome=&room_id=&limit=2")
    assert first.status_code == 200
    ids = re.findall(r'class="scan-link" href="/dashboard/scans/(\d+)"', first.text)
    assert ids == ["4", "3"] and "3 scans match" in first.text
    (next_href,) = re.findall(r'id="next-page" href="([^"]+)"', first.text)
    second = client.get(next_href.replace("&amp;", "&"))
    assert re.findall(r'class="scan-link" href="/dashboard/scans/(\d+)"', second.text) == ["1"]
    assert 'id="next-page"' not in second.text and "last page" in second.text
    rooms = client.get("/dashboard/scans?room_id=2&outcome=new_room").text
    assert re.findall(r'class="scan-link" href="/dashboard/scans/(\d+)"', rooms) == ["2"]


@pytest.mark.parametrize(
    ("query", "says"),
    [
        ("since=yesterday", "2026-01-05T08:00:00Z"),
        ("until=2026-13-01", "not a time"),
        ("outcome=bogus", "recognized"),
        ("room_id=-3", "whole number"),
        ("cursor=nonsense", "cursor"),
        ("limit=0", "limit"),
    ],
)
def test_a_bad_filter_is_refused_saying_what_to_fix(
    client: TestClient, query: str, says: str
) -> None:
    r = client.get(f"/dashboard/scans?{query}")
    assert r.status_code in (400, 422)
    assert says in str(r.json()["detail"])


def test_unknown_pages_are_404_with_a_detail(client: TestClient) -> None:
    for path in ("/dashboard/rooms/99", "/dashboard/scans/99"):
        r = client.get(path)
        assert r.status_code == 404 and "does not exist" in r.json()["detail"]
    assert client.get("/dashboard/jobs?job=dance").status_code == 422


def test_the_jobs_page_lists_runs_with_duration_and_result(client: TestClient) -> None:
    client.post("/v1/scans", json=body(room_points(np.random.default_rng(1)), mode="new_room"))
    assert client.post("/v1/admin/jobs/decay").status_code == 200
    assert client.post("/v1/admin/jobs/merge-duplicates").status_code == 200
    page = client.get("/dashboard/jobs").text
    assert "2 runs recorded" in page
    assert re.search(r"<td>decay</td><td>[^<]+</td>\s*<td>\d+\.\d\d s</td><td>ok</td>", page)
    assert "pruned_points: 0" in page and "compared: 0" in page
    only = client.get("/dashboard/jobs?job=decay").text
    assert "1 runs recorded" in only


def test_the_daemons_bare_address_sends_a_browser_to_the_dashboard(client: TestClient) -> None:
    answer = client.get("/", follow_redirects=False)
    assert answer.status_code == 307 and answer.headers["location"] == "/dashboard"
    assert client.get("/").url.path == "/dashboard"
