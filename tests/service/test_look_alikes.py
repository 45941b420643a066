"""Look-alikes in the daemon: the merge job records them, lost-mode recognition asks a query to
tell a room from them (else ``ambiguous``), and two rooms a recognition finds to be one place
reach the merge job. On SQLite and (when ROOMREC_TEST_PG_URL is set) PostgreSQL."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sqlalchemy import inspect

import roomrec_core
from roomrec_core import Pose2
from service import db
from service.jobs import Jobs
from service.metrics import Metrics
from service.settings import Settings
from service.store import Store
from tests.core.test_recognize import ROOM, TRUTH
from tests.support import app_engine, body, found_room, make_client, measured_edge

pytestmark = pytest.mark.postgres

TWO_FROM_ONE = Pose2(3.0, -1.0, 2.5)  # where room 2's points look like room 1's
ELSEWHERE = Pose2(40.0, -25.0, 1.0)  # where the map puts room 2: far from room 1


def _alike_rooms(store: Store) -> tuple[int, int]:
    """Room 1 (``ROOM``) and room 2, a copy of it in another frame (its points are room 1's
    mapped by ``TWO_FROM_ONE``), which the map puts far from room 1 (``ELSEWHERE``): they
    look alike where they fit, they are not one place."""
    one = found_room(store, ROOM)
    two = found_room(store, TWO_FROM_ONE.apply(ROOM), robot="r2")
    measured_edge(store, one, two, ELSEWHERE)
    return one, two


def _close(got: Pose2, want: Pose2, *, m: float = 0.1, deg: float = 2.0) -> bool:
    dt, dr = got.distance_to(want)
    return dt < m and dr < math.radians(deg)


def _jobs(store: Store, **kw: object) -> Jobs:
    s = Settings(db_url="sqlite://")
    return Jobs(store=store, settings=s, metrics=Metrics(count_rooms=lambda: 0), holder="me", **kw)  # type: ignore[arg-type]


def test_migration_0008_adds_the_look_alike_tables_and_goes_back(db_url: str) -> None:
    engine = db.make_engine(db_url)
    db.upgrade(engine)
    assert {"look_alikes", "merge_candidates"} <= set(db.table_names(engine))
    db.downgrade(engine, "0007")
    assert not {"look_alikes", "merge_candidates"} & set(inspect(engine).get_table_names())
    db.upgrade(engine)
    assert {"look_alikes", "merge_candidates"} <= set(db.table_names(engine))
    engine.dispose()


def test_the_merge_job_records_look_alikes_and_a_merge_drops_them(store: Store) -> None:
    one, two = _alike_rooms(store)
    out = _jobs(store).merge_duplicates()
    assert out["merged"] == 0 and out["refused_by_map"] == 1 and out["look_alikes"] >= 2
    of_one = [r for r in store.look_alikes_of(one) if r.other_room_id == two]
    assert of_one and any(_close(r.other_from_room, TWO_FROM_ONE) for r in of_one)
    assert all(0.5 <= r.share <= 1.0 for r in of_one)
    of_two = [r for r in store.look_alikes_of(two) if r.other_room_id == one]
    assert any(_close(r.other_from_room, TWO_FROM_ONE.inverse()) for r in of_two)
    assert set(store.known_look_alikes()) >= {one, two}
    # a merge that absorbs room 2 drops every record naming it
    s1, s2 = store.get_room(one), store.get_room(two)
    store.apply_merge(survivor=s1, absorbed=s2, survivor_from_absorbed=Pose2(), merged=s1.model)
    assert all(r.other_room_id != two for r in store.look_alikes_of(one))
    assert two not in store.known_look_alikes()


def test_two_rooms_the_map_relates_as_they_fit_are_merged_not_look_alikes(store: Store) -> None:
    one = found_room(store, ROOM)
    two = found_room(store, TWO_FROM_ONE.apply(ROOM), robot="r2")
    measured_edge(store, one, two, TWO_FROM_ONE.inverse())  # the map: one place
    out = _jobs(store).merge_duplicates()
    assert out["merged"] == 1 and out["look_alikes"] == 0
    assert store.look_alikes_of(one) == []


@pytest.mark.parametrize("tracking", [True, False])
def test_a_lost_query_that_cannot_tell_a_room_from_its_look_alike_is_ambiguous(
    tmp_path: Path, tracking: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``decide`` alone calls the two copies one place (its same-place test does not know the
    map); the daemon asks the map (the tracker, or the map's overrule for a scan decided
    alone) and answers ``ambiguous`` naming both, and once the job recorded the look-alikes
    lost-mode ``decide`` gets them."""
    query = TRUTH.inverse().apply(ROOM)
    calls: list[dict[str, Any]] = []
    real = roomrec_core.decide

    def spy(*args: Any, **kwargs: Any) -> Any:
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(roomrec_core, "decide", spy)

    def ask() -> dict[str, Any]:
        r = c.post("/v1/scans", json=body(query, mode="query", robot_id="lost"))
        assert r.status_code == 200
        answer: dict[str, Any] = r.json()
        assert answer["outcome"] == "ambiguous"
        assert {one, two} <= {cand["room_id"] for cand in answer["candidates"]}
        return answer

    with make_client(tmp_path, tracking=tracking) as c:
        store = Store(app_engine(c))
        one, two = _alike_rooms(store)
        ask()
        assert calls[-1].get("look_alikes") is None  # none recorded yet
        assert c.get(f"/v1/rooms/{one}/look-alikes").json() == {"data": [], "count": 0}
        assert c.post("/v1/admin/jobs/merge-duplicates").json()["look_alikes"] >= 2
        listed = c.get(f"/v1/rooms/{one}/look-alikes").json()
        assert two in [r["other_room_id"] for r in listed["data"]] and listed["count"] >= 1
        ask()
        given: dict[int, Any] = calls[-1]["look_alikes"]
        assert two in [k.room_id for k in given[one]] and one in [k.room_id for k in given[two]]
        assert c.get("/v1/rooms/999/look-alikes").status_code == 404


def test_two_rooms_a_scan_finds_one_place_reach_the_merge_job(tmp_path: Path) -> None:
    room_from_other = Pose2(-2.0, 3.0, 0.7)
    rng = np.random.default_rng(15)
    scan = TRUTH.inverse().apply(ROOM) + rng.normal(0.0, 0.02, ROOM.shape)
    with make_client(tmp_path) as c:
        store = Store(app_engine(c))
        one = found_room(store, ROOM)
        two = found_room(store, room_from_other.inverse().apply(ROOM), robot="r2")
        r = c.post("/v1/scans", json=body(scan, robot_id="lost"))
        assert r.status_code == 201 and r.json()["outcome"] == "recognized"
        # the duplicate finder finds nothing here: the pair comes from the scan alone
        jobs = _jobs(store, find_duplicates=lambda models, *, threshold: [])
        out = jobs.merge_duplicates()
        assert out["handed"] >= 1 and out["merged"] == 1
        merge = store.merges()[0]
        assert {merge.survivor, merge.absorbed} == {one, two}
        want = room_from_other if merge.survivor == one else room_from_other.inverse()
        assert _close(merge.transform, want)
        assert store.take_merge_candidates() == []
