"""Tracking through the API: pending merges, transforms on the map, recovery from a false
fix, and the migration that brings them to an existing database."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import create_engine, insert, select

from roomrec_core import Pose2
from service import db
from service.store import tables as t
from tests.support import T0, body, make_client


def _odometry(a: Pose2, b: Pose2) -> dict[str, float]:
    m = a.inverse() @ b
    return {"x": m.x, "y": m.y, "theta": m.theta}


@pytest.fixture
def hall() -> np.ndarray:
    """A long hall of distinct features (world frame), 40 m x 6 m."""
    rng = np.random.default_rng(3)
    pts = []
    while len(pts) < 160:
        p = rng.uniform([0.0, -3.0], [40.0, 3.0])
        if all(np.hypot(*(p - q)) >= 0.7 for q in pts):
            pts.append(p)
    return np.array(pts)


def _view(hall: np.ndarray, at: Pose2, reach_m: float = 7.0) -> np.ndarray:
    local = at.inverse().apply(hall)
    return local[np.hypot(local[:, 0], local[:, 1]) <= reach_m]


def test_a_lost_robots_recognition_waits_for_the_next_scan_and_is_then_merged(
    tmp_path: Path, hall: np.ndarray
) -> None:
    with make_client(tmp_path) as c:
        origin = Pose2(10.0, 0.0, 0.0)
        room = c.post("/v1/scans", json=body(_view(hall, origin), mode="new_room")).json()
        version = c.get(f"/v1/rooms/{room['room_id']}").json()["version"]
        first, second = Pose2(11.0, 0.3, 0.4), Pose2(12.0, 0.2, 0.3)
        lost = c.post("/v1/scans", json=body(_view(hall, first), robot_id="r2", hint=None)).json()
        assert lost["outcome"] == "recognized" and lost["pending"] is True
        assert c.get(f"/v1/rooms/{room['room_id']}").json()["version"] == version
        assert c.get(f"/v1/scans/{lost['scan_id']}").json()["merge_state"] == "pending"
        nxt = c.post(
            "/v1/scans",
            json=body(_view(hall, second), robot_id="r2", odometry=_odometry(first, second)),
        ).json()
        assert nxt["outcome"] == "recognized" and nxt["pending"] is False
        assert c.get(f"/v1/scans/{lost['scan_id']}").json()["merge_state"] == "applied"
        # both scans are in the model now: two merges
        assert c.get(f"/v1/rooms/{room['room_id']}").json()["version"] == version + 1


def test_a_refuted_recognition_is_discarded(tmp_path: Path, hall: np.ndarray) -> None:
    with make_client(tmp_path) as c:
        origin = Pose2(10.0, 0.0, 0.0)
        room = c.post("/v1/scans", json=body(_view(hall, origin), mode="new_room")).json()
        version = c.get(f"/v1/rooms/{room['room_id']}").json()["version"]
        first = Pose2(11.0, 0.3, 0.4)
        lost = c.post("/v1/scans", json=body(_view(hall, first), robot_id="r2", hint=None)).json()
        assert lost["outcome"] == "recognized" and lost["pending"] is True
        # the robot then reports a motion that puts it 25 m away, where nothing is modelled
        far = Pose2(36.0, 0.0, 0.0)
        c.post(
            "/v1/scans", json=body(_view(hall, far), robot_id="r2", odometry=_odometry(first, far))
        )
        assert c.get(f"/v1/scans/{lost['scan_id']}").json()["merge_state"] == "discarded"
        assert c.get(f"/v1/rooms/{room['room_id']}").json()["version"] == version


@pytest.mark.parametrize("odometry", [True, False], ids=["odometry", "scans-overlap"])
def test_walking_down_the_hall_links_rooms_by_their_true_transforms(
    tmp_path: Path, hall: np.ndarray, odometry: bool
) -> None:
    # the motion between scans: sent by the robot, or measured from its scans' overlap
    rng = np.random.default_rng(8)
    with make_client(tmp_path) as c:
        frames: dict[int, Pose2] = {}
        previous = None
        for x in np.arange(3.0, 38.0, 1.5):
            here = Pose2(float(x), float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-1, 1)))
            extra: dict[str, dict[str, float]] = {}
            if previous is not None and odometry:
                extra = {"odometry": _odometry(previous, here)}
            ans = c.post("/v1/scans", json=body(_view(hall, here), **extra)).json()
            if ans["outcome"] == "new_room":
                frames[ans["room_id"]] = here
            if ans.get("founded_room_id") is not None:
                frames[ans["founded_room_id"]] = here
            if ans["outcome"] == "recognized":
                truth = frames[ans["room_id"]].inverse() @ here
                dt, dr = Pose2(**ans["pose"]).distance_to(truth)
                assert dt < 0.3 and dr < math.radians(3), (ans, truth)
            previous = here
        edges = [e for e in c.get("/v1/map").json()["edges"] if e["transform"] is not None]
        assert len(frames) >= 2 and edges, "the hall was not split into linked rooms"
        for e in edges:
            truth = frames[e["a"]].inverse() @ frames[e["b"]]
            dt, dr = Pose2(**e["transform"]).distance_to(truth)
            assert dt < 0.1 and dr < math.radians(1.0), (e, truth)


def test_a_false_fix_is_overruled_within_five_scans(tmp_path: Path, hall: np.ndarray) -> None:
    with make_client(tmp_path) as c:
        origin = Pose2(10.0, 0.0, 0.0)
        room = c.post("/v1/scans", json=body(_view(hall, origin))).json()
        assert room["outcome"] == "new_room"
        # the wheels slipped: the odometry says 8 m forward, the robot moved 0.5 m
        here = Pose2(10.5, 0.0, 0.0)
        motion = {"x": 8.0, "y": 0.0, "theta": 0.0}
        right = False
        for _ in range(5):
            ans = c.post("/v1/scans", json=body(_view(hall, here), odometry=motion)).json()
            assert ans["outcome"] != "recognized" or ans["room_id"] == room["room_id"]
            if ans["outcome"] == "recognized":
                dt, _ = Pose2(**ans["pose"]).distance_to(origin.inverse() @ here)
                assert dt < 0.5, ans  # never a recognition where the false fix says
                right = True
                break
            nxt = Pose2(here.x + 1.0, 0.0, 0.0)
            motion = _odometry(here, nxt)  # the wheels are right again
            here = nxt
        assert right, "still locked out after five scans"


def test_the_migration_keeps_what_an_older_database_holds(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    engine = db.make_engine(url)
    db.upgrade(engine, "0003")
    with engine.begin() as conn:
        room = {
            "version": 1,
            "n_points": 0,
            "uses": 0,
            "cell_size_m": 0.3048,
            "points_xy": b"",
            "weights": b"",
            "last_seen_s": b"",
            "sightings": b"",
            "created_at": T0,
            "updated_at": T0,
        }
        conn.execute(insert(t.Room.__table__), [room, room])
        conn.exec_driver_sql(
            "INSERT INTO edges (a, b, kind, traversals, created_at, updated_at) "
            "VALUES (1, 2, 'transition', 4, '2026-01-05 08:00:00', '2026-01-05 08:00:00')"
        )
        conn.exec_driver_sql(
            "INSERT INTO robots (robot_id, room_id, pose_x, pose_y, pose_theta, pose_travel_m,"
            " updated_at) VALUES ('r1', 2, 1.0, 2.0, 0.5, 0.0, '2026-01-05 08:00:00')"
        )
    db.upgrade(engine)
    with engine.connect() as conn:
        edge = conn.execute(select(t.Edge.__table__)).mappings().one()
        robot = conn.execute(select(t.Robot.__table__)).mappings().one()
    assert (edge["a"], edge["b"], edge["traversals"]) == (1, 2, 4)
    assert edge["tx"] is None and edge["observations"] == 0
    assert (robot["room_id"], robot["pose_x"], robot["track"]) == (2, 1.0, None)
    engine.dispose()
    with make_client(tmp_path, db_url=url) as c:  # the daemon serves the migrated database
        edges = c.get("/v1/map").json()["edges"]
        assert edges[0]["traversals"] == 4 and edges[0]["transform"] is None
        assert c.get("/v1/robots/r1").json()["hypotheses"] == []
        # nothing lost: both rooms are still served, the robot still where it was
        rooms = c.get("/v1/rooms").json()
        assert rooms["count"] == 2 and {r["id"] for r in rooms["data"]} == {1, 2}
        assert c.get("/v1/robots/r1").json()["room_id"] == 2
    create_engine(url).dispose()


def test_an_ambiguous_answer_names_its_rivals_and_distinct_places_nearest_first(
    tmp_path: Path,
) -> None:
    from tests.support import room_points

    with make_client(tmp_path) as c:
        c.post("/v1/scans", json=body(room_points(np.random.default_rng(7)), mode="new_room"))
        few = [[1.0, 2.0], [3.0, -1.0], [-2.0, 0.5]]  # three points fit a room anywhere
        ans = c.post("/v1/scans", json=body(few, mode="query", hint=None, robot_id="r2")).json()
        assert ans["outcome"] == "ambiguous"
        assert len(ans["candidates"]) >= 2
        places = [tuple(p) for p in ans["discriminating"]]
        assert places and len(set(places)) == len(places)
        ranges = [math.hypot(x, y) for x, y in places]
        assert ranges == sorted(ranges)


def test_a_hint_naming_a_merged_room_searches_the_room_it_became(
    tmp_path: Path, hall: np.ndarray
) -> None:
    with make_client(tmp_path) as c:
        origin = Pose2(10.0, 0.0, 0.0)
        pts = _view(hall, origin)
        kept = c.post("/v1/scans", json=body(pts, mode="new_room", robot_id="a")).json()
        twin = c.post("/v1/scans", json=body(pts, mode="new_room", robot_id="b")).json()
        merged = c.post("/v1/admin/jobs/merge-duplicates").json()
        assert merged["merged"] == 1, merged
        survivor = c.get("/v1/map").json()["rooms"][0]["id"]
        absorbed = ({kept["room_id"], twin["room_id"]} - {survivor}).pop()
        here = Pose2(10.5, 0.2, 0.1)
        ans = c.post(
            "/v1/scans", json=body(_view(hall, here), robot_id="c", hint={"room_id": absorbed})
        ).json()
        # the hint is followed through the merge: the room it names now, not every room
        assert ans["searched"] == "hint"
        assert ans["outcome"] == "recognized" and ans["room_id"] == survivor
        assert Pose2(**ans["pose"]).distance_to(origin.inverse() @ here)[0] < 0.3


def test_a_robots_last_scan_model_is_kept_for_its_next_scan(hall: np.ndarray) -> None:
    from roomrec_core import occupied_cells
    from roomrec_core import tracking as tr
    from service.pipeline.tracking import RecentScans

    recent = RecentScans(size=1)
    cells = occupied_cells(_view(hall, Pose2(10.0, 0.0, 0.0)))
    model = tr.scan_model(cells)
    recent.keep("r1", cells, model)
    assert recent.model("r1", cells.copy()) is model  # the same cells, as the database holds
    other = occupied_cells(_view(hall, Pose2(12.0, 0.0, 0.0)))
    rebuilt = recent.model("r1", other)  # another daemon saw the robot's last scan
    assert rebuilt is not model and np.array_equal(rebuilt.points_xy, other)
    recent.keep("r2", other, rebuilt)  # one robot kept: r1 makes way
    assert recent.model("r1", cells) is not model
