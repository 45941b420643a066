"""Where a room's scans were taken (its viewpoints) is stored with its model; rooms stored
before migration 0007 read back without any (scored over all the data, as before)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
from sqlalchemy import inspect, text

from roomrec_core import Pose2
from roomrec_core.model import merge_scan
from service import db
from service.store import ModelUpdate, Store
from service.store.codecs import pack
from tests.support import FakeClock, found_room, room_points


def test_a_rooms_viewpoints_round_trip_and_a_room_without_reads_back_without(
    store: Store,
) -> None:
    pts = room_points(np.random.default_rng(3))
    room_id = found_room(store, pts)
    state = store.get_room(room_id)
    assert state.model.viewpoints_xy.shape == (0, 2)  # a points scan: no one spot
    seen = type(state.model).from_points(pts, viewpoint_xy=(0.0, 0.0))
    merged = merge_scan(seen, pts, Pose2(1.0, 0.5, 0.2), now_s=1.0)
    store.replace_model(ModelUpdate(room_id, state.version, merged))
    again = store.get_room(room_id).model
    assert_allclose(again.viewpoints_xy, [[0.0, 0.0], [1.0, 0.5]], rtol=0, atol=0)


def test_migration_0007_adds_the_viewpoints_and_keeps_the_rooms_before_it(db_url: str) -> None:
    engine = db.make_engine(db_url)
    db.upgrade(engine, "0006")
    now = FakeClock()().replace(tzinfo=None)
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    row = (
        "INSERT INTO rooms (version, n_points, uses, cell_size_m, points_xy, weights, "
        "last_seen_s, sightings, created_at, updated_at) VALUES "
        "(1, 3, 0, 0.3048, :p, :w, :w, :w, :t, :t)"
    )
    with engine.begin() as conn:
        conn.execute(text(row), {"p": pack(pts), "w": pack(np.ones(3)), "t": now})
    db.upgrade(engine)
    assert "viewpoints_xy" in {c["name"] for c in inspect(engine).get_columns("rooms")}
    model = Store(engine).get_room(1).model
    assert_allclose(model.points_xy, pts)
    assert model.viewpoints_xy.shape == (0, 2)
    db.downgrade(engine, "0006")
    assert "viewpoints_xy" not in {c["name"] for c in inspect(engine).get_columns("rooms")}
    db.upgrade(engine)
    engine.dispose()
