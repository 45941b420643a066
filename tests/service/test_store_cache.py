"""The store's model cache, on SQLite and (when ROOMREC_TEST_PG_URL is set) PostgreSQL: what it
hands out is what the database holds at the version the search context read."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from roomrec_core import Pose2, RoomModel
from roomrec_core.model import merge_scan
from service import db
from service.store import ModelCache, ModelKey, ModelUpdate, Store, VersionConflict
from tests.support import FakeClock, found_room, room_points

pytestmark = pytest.mark.postgres


@pytest.fixture
def engine(db_url: str) -> Iterator[object]:
    engine = db.make_engine(db_url)
    db.upgrade(engine)
    yield engine
    engine.dispose()


def _pts(seed: int = 0) -> np.ndarray:
    return room_points(np.random.default_rng(seed))


def _store(engine: object) -> Store:
    return Store(engine, clock=FakeClock())  # type: ignore[arg-type]


def _assert_same_model(a: RoomModel, b: RoomModel) -> None:
    for name in ("points_xy", "weights", "last_seen_s", "sightings"):
        assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.uses, a.cell_size_m) == (b.uses, b.cell_size_m)


def _current(store: Store, room_id: int) -> tuple[ModelKey, RoomModel]:
    ctx = store.search_context("r1")
    (key,) = ctx.keys_of([room_id])
    got = store.models_at([key])[room_id]
    return got.key, got.model


def test_models_at_equals_the_stored_model_after_writes(engine: object) -> None:
    store = _store(engine)
    pts = _pts()
    room_id = found_room(store, pts)
    key, model = _current(store, room_id)
    assert key.version == 1
    _assert_same_model(model, store.get_room(room_id).model)

    merged = merge_scan(model, pts + 0.05, Pose2(), now_s=10.0)
    store.replace_model(ModelUpdate(room_id, key.version, merged))
    key2, model2 = _current(store, room_id)
    assert key2.version == 2
    _assert_same_model(model2, store.get_room(room_id).model)
    _assert_same_model(model2, merged)


def test_a_write_by_another_daemon_is_read_not_served_stale(engine: object) -> None:
    """Two stores on one database (two daemons): each sees the other's model writes."""
    mine, theirs = _store(engine), _store(engine)
    pts = _pts()
    room_id = found_room(mine, pts)
    key, model = _current(mine, room_id)  # now cached in mine

    _, their_model = _current(theirs, room_id)
    moved = merge_scan(their_model, pts + 0.1, Pose2(), now_s=20.0)
    theirs.replace_model(ModelUpdate(room_id, key.version, moved))

    key2, model2 = _current(mine, room_id)
    assert key2.version == key.version + 1
    _assert_same_model(model2, moved)
    with pytest.raises(VersionConflict):  # and mine cannot write over it from the old read
        mine.replace_model(ModelUpdate(room_id, key.version, model))


def test_a_room_deleted_elsewhere_is_not_served_under_a_reused_id(engine: object) -> None:
    """Another daemon deletes a room and founds a new one, which SQLite gives the same id."""
    mine, theirs = _store(engine), _store(engine)
    first = found_room(mine, _pts())
    _current(mine, first)  # cached in mine
    theirs.delete_room(first)
    other = _pts(1) * 0.5 + 7.0
    second = found_room(theirs, other)
    _, model = _current(mine, second)
    _assert_same_model(model, RoomModel.from_points(other))


def test_a_stale_key_reads_the_room_at_its_current_version(engine: object) -> None:
    store = _store(engine)
    pts = _pts()
    room_id = found_room(store, pts)
    old_key, model = _current(store, room_id)
    merged = merge_scan(model, pts, Pose2(), now_s=5.0)
    store.replace_model(ModelUpdate(room_id, old_key.version, merged))
    store.models.drop([room_id])

    got = store.models_at([old_key])[room_id]
    assert got.version == old_key.version + 1
    _assert_same_model(got.model, merged)


def test_model_cache_drops_the_least_recently_used() -> None:
    cache = ModelCache(size=2)
    model = RoomModel.from_points(_pts())
    a, b, c = (ModelKey(i, 1, i) for i in (1, 2, 3))
    cache.put(a, model)
    cache.put(b, model)
    assert cache.get(a) is model  # a is now the most recent
    cache.put(c, model)
    assert cache.get(b) is None
    assert cache.get(a) is model and cache.get(c) is model


def test_the_model_write_without_returning_keys_the_same_state(db_url: str) -> None:
    """Databases without UPDATE ... RETURNING: the write reads the origin scan instead."""
    engine = db.make_engine(db_url)
    db.upgrade(engine)
    engine.dialect.update_returning = False
    try:
        store = _store(engine)
        pts = _pts()
        room_id = found_room(store, pts)
        key, model = _current(store, room_id)
        merged = merge_scan(model, pts, Pose2(), now_s=1.0)
        store.replace_model(ModelUpdate(room_id, key.version, merged))
        assert store.models.get(ModelKey(room_id, key.version + 1, key.origin_scan_id)) is merged
        with pytest.raises(VersionConflict):
            store.replace_model(ModelUpdate(room_id, key.version, merged))
    finally:
        engine.dispose()


def test_the_generic_upsert_inserts_then_updates(engine: object) -> None:
    """The update-then-insert upsert used on databases other than SQLite and PostgreSQL."""
    from datetime import timedelta

    from sqlalchemy import select

    from service.store import tables
    from service.store.upsert import Upsert

    upsert = Upsert("other", tables.Robot, ["robot_id"], ["updated_at"])
    assert upsert.stmt is None
    first = FakeClock()()
    later = first + timedelta(seconds=5)
    with engine.begin() as conn:  # type: ignore[attr-defined]
        upsert(conn, {"robot_id": "r9", "updated_at": first})
        upsert(conn, {"robot_id": "r9", "updated_at": later})
    with engine.connect() as conn:  # type: ignore[attr-defined]
        rows = conn.execute(
            select(tables.Robot.updated_at).where(tables.Robot.robot_id == "r9")
        ).all()
    assert [r[0] for r in rows] == [later]
