"""The store and the jobs, on SQLite and (when ROOMREC_TEST_PG_URL is set) PostgreSQL."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from roomrec_core import Pose2, RoomModel
from roomrec_core.model import merge_scan
from service import db
from service.jobs import Jobs
from service.metrics import Metrics
from service.settings import Settings
from service.store import Invalid, JobBusy, ModelUpdate, Store, VersionConflict
from tests.support import FakeClock, found_room, make_client, room_points, separated_points

pytestmark = pytest.mark.postgres


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


def _jobs(store: Store, **settings: object) -> Jobs:
    s = Settings(db_url="sqlite://", **settings)  # type: ignore[arg-type]
    return Jobs(store=store, settings=s, metrics=Metrics(count_rooms=lambda: 0), holder="me")


def test_migrations_run_from_empty(db_url: str) -> None:
    engine = db.make_engine(db_url)
    db.upgrade(engine)
    assert {
        "rooms",
        "scans",
        "robots",
        "edges",
        "annotations",
        "merges",
        "job_runs",
        "job_leases",
        "alembic_version",
    } <= set(db.table_names(engine))
    engine.dispose()


def test_model_round_trips_bit_exact(store: Store) -> None:
    pts = room_points(np.random.default_rng(3))
    room_id = found_room(store, pts, seen_s=1234.5)
    state = store.get_room(room_id)
    expected = RoomModel.from_points(pts, seen_at_s=1234.5)
    assert_allclose(state.model.points_xy, expected.points_xy, rtol=0, atol=0)
    assert_allclose(state.model.last_seen_s, 1234.5)
    assert state.record.origin_scan_id is not None and state.record.version == 1


def test_stale_model_update_is_refused(store: Store) -> None:
    pts = room_points(np.random.default_rng(3))
    room_id = found_room(store, pts)
    state = store.get_room(room_id)
    merged = merge_scan(state.model, pts, Pose2(), now_s=1.0)
    store.replace_model(ModelUpdate(room_id, state.record.version, merged))
    with pytest.raises(VersionConflict):
        store.replace_model(ModelUpdate(room_id, state.record.version, merged))
    assert store.get_room(room_id).record.version == 2


def test_a_job_lease_is_exclusive_and_not_taken_again_by_its_own_holder(store: Store) -> None:
    held = store.take_job("decay", "daemon-a/1", ttl_s=30)
    with pytest.raises(JobBusy, match="daemon-a/1") as busy:
        store.take_job("decay", "daemon-b/1", ttl_s=30)
    assert busy.value.holder == "daemon-a/1"
    with pytest.raises(JobBusy):  # its own holder does not enter it again
        store.take_job("decay", "daemon-a/1", ttl_s=30)
    other = store.take_job("merge-duplicates", "daemon-b/1", ttl_s=30)  # another job
    assert held.renew()
    held.release()
    store.take_job("decay", "daemon-b/2", ttl_s=30).release()
    other.release()


def test_a_sqlite_lease_expires_on_the_database_clock_unless_renewed(
    store: Store, clock: FakeClock
) -> None:
    if store.engine.dialect.name != "sqlite":
        pytest.skip("PostgreSQL holds an advisory lock, released with its connection")
    dead = store.take_job("decay", "killed/1", ttl_s=0.3)
    clock.advance(3600)  # the daemon's clock does not matter, the database's does
    with pytest.raises(JobBusy):
        store.take_job("decay", "daemon-b/1", ttl_s=30)
    time.sleep(0.4)
    alive = store.take_job("decay", "daemon-b/1", ttl_s=30)
    assert not dead.renew()  # the dead holder's lease is gone: it cannot renew it
    dead.release()  # nor release the new holder's
    with pytest.raises(JobBusy, match="daemon-b/1"):
        store.take_job("decay", "daemon-c/1", ttl_s=30)
    alive.release()


def test_a_run_is_refused_and_recorded_while_another_daemon_holds_the_job(store: Store) -> None:
    held = store.take_job("decay", "other-daemon/1", ttl_s=30)
    with pytest.raises(JobBusy, match="other-daemon/1"):
        _jobs(store).decay()
    held.release()
    runs = store.stats()["last_job_runs"]["decay"]
    assert runs["status"] == "refused"
    assert runs["detail"] == {"running": "other-daemon/1"}


def test_failing_job_is_recorded_and_runs_again_next_time(
    store: Store, monkeypatch: pytest.MonkeyPatch
) -> None:
    jobs = _jobs(store)
    calls = {"n": 0}

    def flaky() -> dict[str, int]:
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("database hiccup")
        return {"rooms": 0, "pruned_points": 0}

    monkeypatch.setattr(jobs, "decay_and_prune", flaky)
    with pytest.raises(Exception, match="hiccup"):
        jobs.decay(trigger="schedule")
    assert jobs.decay(trigger="schedule")["ran"] is True  # the lease was released
    runs = store.stats()["last_job_runs"]["decay"]
    assert runs["status"] == "ok"


def test_decay_prunes_points_not_seen_for_many_half_lives(store: Store, clock: FakeClock) -> None:
    pts = room_points(np.random.default_rng(5))
    now_s = clock().timestamp()
    room_id = found_room(store, pts, seen_s=now_s)
    state = store.get_room(room_id)
    # Seen again an hour (one half-life) later, except the first point: an object that
    # vanished. Its weight is then 0.5, above the 0.3 threshold, so the merge keeps it.
    clock.advance(3600)
    model = state.model
    kept = model.points_xy[1:]
    merged = merge_scan(
        model,
        kept,
        Pose2(),
        now_s=clock().timestamp(),
        config=Settings(weighting_scheme="time_decay", half_life_s=3600).maintenance_config(),
    )
    store.replace_model(ModelUpdate(room_id, state.record.version, merged))
    assert len(store.get_room(room_id).model) == len(model)
    clock.advance(3600)  # vanished point: 1/4 < 0.3; the others, seen twice: 2/2 = 1
    out = _jobs(store, weighting_scheme="time_decay", half_life_s=3600).decay()
    assert out == {"ran": True, "rooms": 1, "pruned_points": 1}
    after = store.get_room(room_id).model
    assert len(after) == len(model) - 1
    d = np.linalg.norm(after.points_xy - model.points_xy[0], axis=1)
    assert d.min() > 0.1  # the vanished point is gone


def test_merge_moves_everything_into_the_survivor_frame(store: Store) -> None:
    """apply_merge with a known transform: scans, robots, annotations, edges follow it."""
    rng = np.random.default_rng(11)
    pts = room_points(rng)
    tf = Pose2(2.0, -1.0, math.pi / 2)  # survivor_from_absorbed
    survivor_id = found_room(store, pts, robot="r1")
    absorbed_id = found_room(store, tf.inverse().apply(pts), robot="r2")
    third = found_room(store, room_points(rng) + 50.0, robot="r2")  # r2: absorbed -> third
    ann = store.add_annotation(absorbed_id, kind="door", label="d", x=1.0, y=0.0)
    store.add_edge(survivor_id, absorbed_id, "door")
    survivor, absorbed = store.get_room(survivor_id), store.get_room(absorbed_id)
    from roomrec_core.model import merge_models

    merged = merge_models(survivor.model, absorbed.model, tf)
    store.apply_merge(
        survivor=survivor, absorbed=absorbed, survivor_from_absorbed=tf, merged=merged
    )

    gone = store.get_room(absorbed_id).record
    assert gone.merged_into == survivor_id
    assert store.resolve_room_id(absorbed_id) == survivor_id
    assert [r.id for r in store.list_rooms()] == [survivor_id, third]
    moved = store.annotations(survivor_id)
    assert [a.id for a in moved] == [ann.id]
    assert_allclose([moved[0].x, moved[0].y], tf.apply([[1.0, 0.0]])[0], atol=1e-9)
    absorbed_scan = store.get_scan(absorbed.record.origin_scan_id or 0)
    assert absorbed_scan.room_id == survivor_id and absorbed_scan.pose is not None
    assert_allclose(
        [absorbed_scan.pose.x, absorbed_scan.pose.y, absorbed_scan.pose.theta],
        [tf.x, tf.y, tf.theta],
        atol=1e-9,
    )
    _, edges = store.world_map()
    # r2's transition absorbed -> third now starts at the survivor; the door edge between
    # the two became a self-loop and went away.
    assert sorted((e.a, e.b, e.kind) for e in edges) == [(survivor_id, third, "transition")]
    m = store.merges()[0]
    assert (m.survivor, m.absorbed) == (survivor_id, absorbed_id)
    assert m.absorbed_origin_scan_id == absorbed.record.origin_scan_id
    with pytest.raises(VersionConflict):  # a stale merge is refused
        store.apply_merge(
            survivor=survivor, absorbed=absorbed, survivor_from_absorbed=tf, merged=merged
        )


def test_unknown_hint_room_is_invalid(store: Store) -> None:
    with pytest.raises(Invalid, match="room 5"):
        store.resolve_room_id(5)


def test_merge_job_merges_a_duplicate_room(store: Store, clock: FakeClock) -> None:
    rng = np.random.default_rng(21)
    pts = room_points(rng, n=70)
    tf = Pose2(1.0, 0.5, 0.7)
    a = found_room(store, pts)
    b = found_room(store, tf.inverse().apply(pts[5:]), robot="r2")
    clock.advance(10)
    out = _jobs(store).merge_duplicates()
    counts = {k: out[k] for k in ("ran", "merged", "compared", "refused_by_map", "handed")}
    assert counts == {"ran": True, "merged": 1, "compared": 1, "refused_by_map": 0, "handed": 0}
    assert out["look_alikes"] == 0 and out["look_alike_ms_per_room"] >= 0.0  # one room left
    m = store.merges()[0]
    assert {m.survivor, m.absorbed} == {a, b}
    expected = tf if m.survivor == a else tf.inverse()
    d_m, d_rad = m.transform.distance_to(expected)
    assert d_m < 0.05 and d_rad < math.radians(1)
    assert store.get_robot("r2").room_id == m.survivor
    assert len(store.list_rooms()) == 1
    assert clock() - store.merges()[0].at < timedelta(seconds=1)


def test_deleting_a_survivor_deletes_the_rooms_merged_into_it(store: Store) -> None:
    rng = np.random.default_rng(2)
    pts = room_points(rng)
    a, b = found_room(store, pts), found_room(store, pts, robot="r2")
    sa, sb = store.get_room(a), store.get_room(b)
    store.apply_merge(survivor=sa, absorbed=sb, survivor_from_absorbed=Pose2(), merged=sa.model)
    store.delete_room(a)
    assert store.list_rooms(include_merged=True) == []


@dataclass(frozen=True)
class Pair:
    survivor_id: int
    absorbed_id: int
    survivor_from_absorbed: Pose2


def test_merge_job_merges_the_pairs_it_is_given_once_each(store: Store) -> None:
    """The job's own logic, with a known pair: models combined in the survivor's frame."""
    rng = np.random.default_rng(8)
    pts = separated_points(rng, 40)
    tf = Pose2(0.5, 2.0, -0.8)
    a = found_room(store, pts)
    b = found_room(store, tf.inverse().apply(pts), robot="r2")
    c = found_room(store, room_points(rng) + 40.0, robot="r3")
    found: list[object] = []

    def finder(models: dict[int, RoomModel], *, threshold: float) -> list[Pair]:
        found.append((sorted(models), threshold))
        # b into a, and a stale pair that names the absorbed room again.
        return [Pair(a, b, tf), Pair(b, c, Pose2())]

    s = Settings(db_url="sqlite://", duplicate_threshold=0.65)
    jobs = Jobs(
        store=store,
        settings=s,
        metrics=Metrics(count_rooms=lambda: 0),
        holder="me",
        find_duplicates=finder,
    )
    out = jobs.merge_duplicates()
    counts = {k: out[k] for k in ("ran", "merged", "compared", "refused_by_map")}
    assert counts == {"ran": True, "merged": 1, "compared": 3, "refused_by_map": 0}
    assert found == [([a, b, c], 0.65)]
    merged = store.get_room(a)
    assert merged.record.version == 2
    # Every absorbed point lands on a survivor point: weights add, nothing is added.
    assert len(merged.model) == len(store.get_room(b).model)
    assert_allclose(merged.model.weights, 2.0)
    assert store.get_room(b).record.merged_into == a
    assert store.get_room(c).record.merged_into is None
    assert store.get_robot("r2").room_id == a


def test_merge_job_failure_is_answered_with_detail(tmp_path: Path) -> None:
    with make_client(tmp_path, raise_server_exceptions=False) as c:
        jobs = c.app.state.roomrec.jobs  # type: ignore[attr-defined]

        def broken(models: object, *, threshold: float) -> list[Pair]:
            raise RuntimeError("finder exploded")

        jobs.find_duplicates = broken
        r = c.post("/v1/admin/jobs/merge-duplicates")
        assert r.status_code == 500
        assert "finder exploded" in r.json()["detail"]
        assert c.get("/healthz").status_code == 200


def test_two_daemons_starting_a_job_at_once_run_it_once(store: Store) -> None:
    runs: list[str] = []
    daemons = [_jobs(store), _jobs(store)]
    for name, jobs in zip(("a", "b"), daemons, strict=True):
        jobs.holder = jobs.guard.holder = name

        def slow(name: str = name) -> dict[str, int]:
            runs.append(name)
            time.sleep(1.0)  # long enough that the other daemon tries while this one runs
            return {"rooms": 0, "pruned_points": 0}

        jobs.decay_and_prune = slow  # type: ignore[method-assign]
    start = threading.Barrier(2)
    results: list[object] = []

    def go(jobs: Jobs) -> None:
        start.wait()
        try:
            results.append(jobs.decay(trigger="schedule")["ran"])
        except JobBusy as exc:
            results.append(exc)

    threads = [threading.Thread(target=go, args=(j,)) for j in daemons]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(runs) == 1
    assert results.count(True) == 1
    (refused,) = [r for r in results if isinstance(r, JobBusy)]
    assert refused.holder is not None and refused.holder.startswith(runs[0] + "/")


def test_two_threads_of_one_daemon_never_run_a_job_together(store: Store) -> None:
    jobs = _jobs(store)
    inside = threading.Event()
    release = threading.Event()

    def slow() -> dict[str, int]:
        inside.set()
        release.wait(5)
        return {"rooms": 0, "pruned_points": 0}

    jobs.decay_and_prune = slow  # type: ignore[method-assign]
    first = threading.Thread(target=jobs.decay)
    first.start()
    assert inside.wait(5)
    with pytest.raises(JobBusy, match="me/"):
        jobs.decay()
    release.set()
    first.join()
    assert jobs.decay()["ran"] is True


def test_shutdown_stops_a_merge_between_two_pairs(store: Store) -> None:
    rng = np.random.default_rng(8)
    rooms = [found_room(store, room_points(rng) + 40.0 * i, robot=f"r{i}") for i in range(4)]
    pairs = [Pair(rooms[0], r, Pose2()) for r in rooms[1:]]
    jobs = _jobs(store)
    jobs.find_duplicates = lambda models, *, threshold: pairs
    merges: list[int] = []
    apply_merge = store.apply_merge

    def counted(**kwargs: object) -> None:
        merges.append(1)
        apply_merge(**kwargs)  # type: ignore[arg-type]
        jobs.guard.stop.set()  # the daemon stops during the first merge

    store.apply_merge = counted  # type: ignore[method-assign]
    out = jobs.merge_duplicates()
    assert out["merged"] == 1 and len(merges) == 1
    assert len(store.list_rooms()) == 3  # one merge, complete; the others not begun
    assert store.stats()["last_job_runs"]["merge-duplicates"]["detail"]["stopped"] is True
    assert jobs.shutdown(1.0)


def test_migration_0003_stores_a_lost_robots_hint_as_null(db_url: str) -> None:
    from sqlalchemy import text

    engine = db.make_engine(db_url)
    db.upgrade(engine, "0002")
    row = (
        "INSERT INTO scans (robot_id, taken_at, received_at, mode, hint, feature_kind, "
        "n_features, features) VALUES ('r1', :t, :t, 'localize', 'lost', 'points', 0, :f)"
    )
    hint = text("SELECT hint FROM scans")
    with engine.begin() as conn:
        conn.execute(text(row), {"t": FakeClock()().replace(tzinfo=None), "f": b""})
    db.upgrade(engine)
    with engine.connect() as conn:
        assert conn.scalar(hint) == "null"
    db.downgrade(engine, "0002")
    with engine.connect() as conn:
        assert conn.scalar(hint) == "lost"
    engine.dispose()
