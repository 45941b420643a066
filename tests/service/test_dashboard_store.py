"""The dashboard's data in the store, on SQLite and (when ROOMREC_TEST_PG_URL is set)
PostgreSQL: the paged lists (scans, robots, job runs), each room's history, and migration
0006 up and down."""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np
import pytest
from numpy.testing import assert_allclose
from sqlalchemy import inspect, text

from roomrec_core import Pose2
from roomrec_core.model import merge_models, merge_scan
from service import db
from service.domain import ABSENT
from service.jobs import Jobs
from service.metrics import Metrics
from service.settings import Settings
from service.store import (
    PENDING,
    CandidateRecord,
    Invalid,
    JobBusy,
    MatchRecord,
    ModelUpdate,
    NewScan,
    Page,
    RobotFixed,
    ScanFilter,
    ScanOutcome,
    ScanReport,
    Store,
    cursors,
)
from tests.support import FakeClock, found_room, room_points

pytestmark = pytest.mark.postgres


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@dataclass(frozen=True)
class Stored:
    """A scan as the test stored it: what the list must answer about it."""

    id: int
    robot_id: str
    outcome: str | None
    room_id: int | None
    taken_at: datetime


def _store_scan(
    store: Store, robot_id: str, outcome: str | None, room_id: int | None, taken_at: datetime
) -> Stored:
    scan_id, _ = store.receive_scan(
        NewScan(robot_id, taken_at, "localize", ABSENT, "points", np.zeros((3, 2)))
    )
    if outcome is not None:
        placed = room_id is not None
        store.record_outcome(
            ScanOutcome(
                scan_id,
                robot_id,
                outcome,
                "all",
                room_id=room_id,
                pose=Pose2(1.0, 2.0, 0.5) if placed else None,
                match=MatchRecord(0.8, 40, 50, 0.01) if placed else None,
                robot=RobotFixed() if placed else None,
            )
        )
    return Stored(scan_id, robot_id, outcome, room_id, taken_at)


@pytest.fixture
def scans(store: Store, clock: FakeClock) -> list[Stored]:
    """37 scans of three robots in two rooms with every outcome, 10 s apart (ids ascending),
    after the two rooms' origin scans; plus those two."""
    rng = np.random.default_rng(4)
    a = found_room(store, room_points(rng), robot="r0")
    b = found_room(store, room_points(rng) + 30.0, robot="r0")
    stored = [
        Stored(store.get_room(r).record.origin_scan_id or 0, "r0", "new_room", r, clock())
        for r in (a, b)
    ]
    outcomes = ["recognized", "ambiguous", "recognized", "unrecognized", None, "new_room"]
    for i in range(37):
        clock.advance(10)
        outcome = outcomes[i % len(outcomes)]
        room = (a, b)[i % 2] if outcome in ("recognized", "new_room") else None
        stored.append(_store_scan(store, f"r{1 + i % 3}", outcome, room, clock()))
    return stored


def _walk(store: Store, where: ScanFilter, limit: int) -> tuple[list[int], list[int]]:
    """Every page of the list: the ids in order and each page's count."""
    ids: list[int] = []
    counts: list[int] = []
    cursor = None
    for _ in range(1000):
        page = store.list_scans(where, limit, cursor)
        ids += [s.id for s in page.items]
        counts.append(page.count)
        cursor = page.next_cursor
        if cursor is None:
            return ids, counts
    raise AssertionError("the cursor never reached the end")


def test_the_cursor_walks_every_scan_once_newest_first(store: Store, scans: list[Stored]) -> None:
    ids, counts = _walk(store, ScanFilter(), limit=5)
    assert ids == sorted((s.id for s in scans), reverse=True)
    assert set(counts) == {len(scans)}
    assert len(counts) == math.ceil(len(scans) / 5)


def test_a_page_that_ends_exactly_at_the_last_scan_has_no_next_cursor(
    store: Store, scans: list[Stored]
) -> None:
    page = store.list_scans(ScanFilter(), len(scans))
    assert len(page.items) == len(scans) and page.next_cursor is None
    first = store.list_scans(ScanFilter(), len(scans) - 1)
    assert first.next_cursor is not None
    last = store.list_scans(ScanFilter(), 5, first.next_cursor)
    assert [s.id for s in last.items] == [min(s.id for s in scans)] and last.next_cursor is None


def test_scans_stored_during_a_walk_shift_no_page(
    store: Store, scans: list[Stored], clock: FakeClock
) -> None:
    first = store.list_scans(ScanFilter(), 10)
    newer = [_store_scan(store, "r9", "ambiguous", None, clock()) for _ in range(4)]
    rest, _ = _walk_from(store, first.next_cursor)
    before = sorted((s.id for s in scans), reverse=True)
    assert [s.id for s in first.items] + rest == before  # each old scan once, in order
    fresh = store.list_scans(ScanFilter(), 4)
    assert [s.id for s in fresh.items] == sorted((s.id for s in newer), reverse=True)
    assert fresh.count == len(scans) + 4


def _walk_from(store: Store, cursor: str | None) -> tuple[list[int], int]:
    ids: list[int] = []
    pages = 0
    while cursor is not None:
        page = store.list_scans(ScanFilter(), 10, cursor)
        ids += [s.id for s in page.items]
        cursor, pages = page.next_cursor, pages + 1
    return ids, pages


@pytest.mark.parametrize(
    "where",
    [
        {"robot_id": "r2"},
        {"outcome": "recognized"},
        {"outcome": PENDING},
        {"room_id": "b"},
        {"since": 5, "until": 23},
        {"robot_id": "r1", "outcome": "recognized", "room_id": "a"},
        {"robot_id": "r3", "since": 12},
        {"outcome": "ambiguous", "until": 30},
        {"robot_id": "nobody"},
    ],
)
def test_filters_combine_and_count_what_they_select(
    store: Store, scans: list[Stored], where: dict[str, object]
) -> None:
    rooms = {"a": scans[0].room_id, "b": scans[1].room_id}
    t = [s.taken_at for s in scans]
    f = ScanFilter(
        robot_id=where.get("robot_id"),  # type: ignore[arg-type]
        outcome=where.get("outcome"),  # type: ignore[arg-type]
        room_id=rooms[where["room_id"]] if "room_id" in where else None,  # type: ignore[index]
        since=t[where["since"]] if "since" in where else None,  # type: ignore[index]
        until=t[where["until"]] if "until" in where else None,  # type: ignore[index]
    )

    def selected(s: Stored) -> bool:
        return (
            (f.robot_id is None or s.robot_id == f.robot_id)
            and (f.outcome is None or s.outcome == (None if f.outcome == PENDING else f.outcome))
            and (f.room_id is None or s.room_id == f.room_id)
            and (f.since is None or s.taken_at >= f.since)
            and (f.until is None or s.taken_at < f.until)
        )

    expected = sorted((s.id for s in scans if selected(s)), reverse=True)
    ids, counts = _walk(store, f, limit=3)
    assert ids == expected
    assert set(counts) == {len(expected)}


def test_a_scan_keeps_its_report_with_its_outcome_and_lists_without_features(
    store: Store, scans: list[Stored], clock: FakeClock
) -> None:
    room = scans[0].room_id
    assert room is not None
    report = ScanReport(
        (
            CandidateRecord(room, Pose2(1.0, 2.0, 0.5), 0.8, 0.01),
            CandidateRecord(room, Pose2(-1.0, 0.0, 3.0), 0.7, None),  # variance not known
        ),
        np.array([[1.0, 0.5], [2.0, -1.0]]),
        12.5,
    )
    scan_id, _ = store.receive_scan(
        NewScan("r5", clock(), "localize", ABSENT, "points", np.zeros((7, 2)))
    )
    store.record_outcome(ScanOutcome(scan_id, "r5", "ambiguous", "all", report=report))
    row = store.list_scans(ScanFilter(), 1).items[0]
    assert (row.id, row.outcome, row.room_id, row.n_features) == (scan_id, "ambiguous", None, 7)
    assert row.latency_ms == 12.5 and row.pose is None
    kept = store.get_scan(scan_id).report
    assert kept is not None and kept.candidates == report.candidates
    assert_allclose(kept.discriminating, report.discriminating)
    assert kept.latency_ms == 12.5
    listed = next(s for s in store.list_scans(ScanFilter(), 50).items if s.id == scans[2].id)
    assert (listed.matched_fraction, listed.variance) == (0.8, 0.01)
    assert store.get_scan(scans[2].id).report is None  # no report kept: null, not made up


@pytest.mark.parametrize(
    "cursor",
    [
        "garbage!",
        "",
        cursors.encode("robots", 5),  # another list's
        cursors.encode("scans", "5"),
        cursors.encode("scans", -1),
        cursors.encode("scans", 2**31),
        cursors.encode("scans", True),  # type: ignore[arg-type]
        "x" * 500,
    ],
)
def test_a_cursor_the_list_did_not_give_is_invalid(store: Store, cursor: str) -> None:
    with pytest.raises(Invalid, match="cursor"):
        store.list_scans(ScanFilter(), 10, cursor or "=")


def test_robots_are_listed_by_id_with_their_last_scans_time(
    store: Store, scans: list[Stored]
) -> None:
    pages: list[Page] = []  # type: ignore[type-arg]
    cursor = None
    while True:
        page = store.list_robots(2, cursor)
        pages.append(page)
        if (cursor := page.next_cursor) is None:
            break
    robots = [r for p in pages for r in p.items]
    assert [r.robot_id for r in robots] == ["r0", "r1", "r2", "r3"]
    assert {p.count for p in pages} == {4}
    for robot in robots:  # a scan still being processed has not reached its robot yet
        mine = [s for s in scans if s.robot_id == robot.robot_id and s.outcome is not None]
        last = max(mine, key=lambda s: s.id)
        assert robot.last_scan_id == last.id
        assert robot.last_taken_at == last.taken_at
    assert store.get_robot("r1").last_taken_at == robots[1].last_taken_at
    with pytest.raises(Invalid, match="cursor"):
        store.list_robots(2, cursors.encode("scans", 3))


def _jobs(store: Store, **settings: object) -> Jobs:
    s = Settings(db_url="sqlite://", **settings)  # type: ignore[arg-type]
    return Jobs(store=store, settings=s, metrics=Metrics(count_rooms=lambda: 0), holder="me")


def test_job_runs_are_listed_newest_first_with_duration_and_result(
    store: Store, clock: FakeClock
) -> None:
    jobs = _jobs(store)
    jobs.decay()
    clock.advance(60)
    jobs.merge_duplicates(trigger="schedule")
    clock.advance(60)
    held = store.take_job("decay", "other-daemon/1", ttl_s=60)
    with pytest.raises(JobBusy):
        jobs.decay()
    held.release()
    runs = store.list_job_runs(None, 10)
    assert [(r.job, r.status, r.trigger) for r in runs.items] == [
        ("decay", "refused", "admin"),
        ("merge-duplicates", "ok", "schedule"),
        ("decay", "ok", "admin"),
    ]
    assert runs.count == 3 and runs.next_cursor is None
    assert runs.items[0].detail == {"running": "other-daemon/1"}
    counts = ("merged", "compared", "refused_by_map", "handed", "look_alikes")
    assert {k: runs.items[1].detail[k] for k in counts} == dict.fromkeys(counts, 0)
    assert all(r.duration_s >= 0 and r.holder == "me" for r in runs.items)
    decays = store.list_job_runs("decay", 1)
    assert [r.status for r in decays.items] == ["refused"] and decays.count == 2
    more = store.list_job_runs("decay", 1, decays.next_cursor)
    assert [r.status for r in more.items] == ["ok"] and more.next_cursor is None


def test_a_rooms_history_records_every_model_change(store: Store, clock: FakeClock) -> None:
    settings = {"weighting_scheme": "time_decay", "half_life_s": 3600}
    config = Settings(db_url="sqlite://", **settings).maintenance_config()  # type: ignore[arg-type]
    rng = np.random.default_rng(9)
    pts = room_points(rng, n=70)
    now_s = clock().timestamp()
    room = found_room(store, pts, seen_s=now_s)
    origin = store.get_room(room).record.origin_scan_id
    # a scan merged as the pipeline does, seeing all but the first point
    clock.advance(3600)
    scan = _store_scan(store, "r1", None, None, clock())
    state = store.get_room(room)
    merged = merge_scan(state.model, pts[1:], Pose2(), now_s=clock().timestamp(), config=config)
    store.record_outcome(
        ScanOutcome(
            scan.id,
            "r1",
            "recognized",
            "hint",
            room,
            Pose2(),
            model=ModelUpdate(room, state.version, merged),
            robot=RobotFixed(),
        )
    )
    # a duplicate of it absorbed by it
    tf = Pose2(1.0, 0.5, 0.7)
    dup = found_room(store, tf.inverse().apply(pts[5:]), robot="r2", seen_s=now_s)
    survivor, absorbed = store.get_room(room), store.get_room(dup)
    both = merge_models(survivor.model, absorbed.model, tf, config=config)
    store.apply_merge(survivor=survivor, absorbed=absorbed, survivor_from_absorbed=tf, merged=both)
    # decay two half-lives later prunes what was not seen again
    clock.advance(2 * 3600)
    before = len(store.get_room(room).model)
    out = _jobs(store, **settings).decay()
    assert out["pruned_points"] > 0

    final = store.get_room(room)
    history = store.room_history(room, 50)
    versions = history.versions.items
    assert [v.change.cause for v in versions] == ["decay", "merge", "scan", "founded"]
    assert [v.version for v in versions] == [4, 3, 2, 1] and final.record.version == 4
    assert history.versions.count == 4 and history.versions.next_cursor is None
    assert versions[3].change.scan_ids == (origin,)
    assert versions[2].change.scan_ids == (scan.id,)
    assert versions[1].change.other_room_id == dup
    assert versions[0].change.pruned_points == before - len(final.model) == out["pruned_points"]
    assert versions[0].n_points == len(final.model)
    assert versions[0].total_weight == pytest.approx(float(final.model.weights.sum()))
    assert versions[1].n_points == len(both)
    assert versions[0].at == clock() and versions[3].at == clock() - timedelta(hours=3)
    assert [(m.survivor, m.absorbed) for m in history.merges] == [(room, dup)]
    assert_allclose(
        [history.merges[0].transform.x, history.merges[0].transform.theta], [tf.x, tf.theta]
    )
    assert history.absorbed_by is None and history.merged_into is None
    gone = store.room_history(dup, 50)
    assert [v.change.cause for v in gone.versions.items] == ["merged_into", "founded"]
    assert gone.versions.items[0].change.other_room_id == room
    assert gone.merged_into == room and gone.absorbed_by is not None
    assert gone.merges == ()
    # paged like the other lists
    top = store.room_history(room, 3)
    rest = store.room_history(room, 3, top.versions.next_cursor)
    assert [v.version for v in top.versions.items + rest.versions.items] == [4, 3, 2, 1]


def test_a_version_conflict_records_no_version(store: Store) -> None:
    room = found_room(store, room_points(np.random.default_rng(1)))
    state = store.get_room(room)
    store.replace_model(ModelUpdate(room, state.version, state.model))
    from service.store import VersionConflict

    with pytest.raises(VersionConflict):
        store.replace_model(ModelUpdate(room, state.version, state.model))  # stale
    assert [v.version for v in store.room_history(room, 10).versions.items] == [2, 1]


def test_migration_0006_adds_the_report_and_the_history_and_takes_them_away(
    db_url: str,
) -> None:
    engine = db.make_engine(db_url)
    db.upgrade(engine, "0005")
    row = (
        "INSERT INTO scans (robot_id, taken_at, received_at, mode, hint, feature_kind, "
        "n_features, features, outcome) VALUES ('r1', :t, :t, 'localize', 'absent', "
        "'points', 0, :f, 'ambiguous')"
    )
    with engine.begin() as conn:
        conn.execute(text(row), {"t": FakeClock()().replace(tzinfo=None), "f": b""})
    db.upgrade(engine)
    insp = inspect(engine)
    assert {"candidates", "discriminating", "latency_ms"} <= {
        c["name"] for c in insp.get_columns("scans")
    }
    indexes = {i["name"] for i in insp.get_indexes("scans")}
    assert {"ix_scans_by_robot", "ix_scans_by_outcome", "ix_scans_by_taken_at"} <= indexes
    assert "room_versions" in insp.get_table_names()
    store = Store(engine)
    old = store.get_scan(1)
    assert old.outcome == "ambiguous" and old.report is None  # an old row: null, not made up
    assert [s.id for s in store.list_scans(ScanFilter(outcome="ambiguous"), 5).items] == [1]
    db.downgrade(engine, "0005")
    insp = inspect(engine)
    assert "room_versions" not in insp.get_table_names()
    assert "latency_ms" not in {c["name"] for c in insp.get_columns("scans")}
    assert {"ix_scans_robot_id", "ix_scans_room_id"} <= {
        i["name"] for i in insp.get_indexes("scans")
    }
    with engine.connect() as conn:
        assert conn.scalar(text("SELECT outcome FROM scans")) == "ambiguous"
    db.upgrade(engine)  # and up again
    engine.dispose()
