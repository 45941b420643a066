"""match and decide on synthetic room-like point sets with known answers."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core import Pose2, RoomModel, decide, match, recognize

SPACING_M = 0.5  # features at least this far apart: one per 1-foot cell in any frame


def _spaced(rng: np.random.Generator, candidates: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Add candidate points that are at least SPACING_M from every kept point."""
    out = list(keep)
    for p in candidates:
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= SPACING_M for q in out):
            out.append(p)
    return np.array(out)


def room(rng: np.random.Generator, *, width_m: float = 7.0, depth_m: float = 5.0) -> np.ndarray:
    """A room-like point set: four walls with corners and a door gap, plus furniture."""
    xs = np.arange(0.0, width_m + 1e-9, SPACING_M)
    ys = np.arange(0.0, depth_m + 1e-9, SPACING_M)
    walls = np.concatenate(
        (
            np.column_stack((xs, np.zeros_like(xs))),
            np.column_stack(
                (xs[(xs < 2.0) | (xs > 3.1)], np.full((xs < 2.0).sum() + (xs > 3.1).sum(), depth_m))
            ),
            np.column_stack((np.zeros_like(ys), ys)),
            np.column_stack((np.full_like(ys, width_m), ys)),
        )
    )
    walls = walls + rng.normal(0.0, 0.01, walls.shape)
    clutter = rng.uniform([0.6, 0.6], [width_m - 0.6, depth_m - 0.6], size=(30, 2))
    pts = _spaced(rng, clutter, walls[:1])
    pts = _spaced(rng, walls[1:], pts)
    return pts - [width_m / 2, depth_m / 2]


def corridor(*, length_m: float = 16.0, width_m: float = 2.0) -> np.ndarray:
    """Two long featureless parallel walls: slides along its axis."""
    xs = np.arange(-length_m / 2, length_m / 2 + 1e-9, SPACING_M)
    return np.concatenate(
        (
            np.column_stack((xs, np.full_like(xs, -width_m / 2))),
            np.column_stack((xs, np.full_like(xs, width_m / 2))),
        )
    )


ROOM = room(np.random.default_rng(11))
TRUTH = Pose2(1.3, -0.8, 2.2)  # the data (scan) frame in the room frame


def test_match_recovers_a_known_transform_without_noise() -> None:
    model = RoomModel.from_points(ROOM)
    data = TRUTH.inverse().apply(ROOM)
    m = match(model, data)
    assert m is not None
    assert_allclose([m.pose.x, m.pose.y], [TRUTH.x, TRUTH.y], atol=0.01)
    assert abs(math.remainder(m.pose.theta - TRUTH.theta, 2 * math.pi)) < math.radians(0.1)
    assert m.matched_fraction == 1.0
    assert m.matched_points == len(model)
    assert m.variance < 1e-6


def test_match_recovers_the_transform_of_a_partial_noisy_view() -> None:
    rng = np.random.default_rng(12)
    seen = ROOM[rng.random(len(ROOM)) < 0.8]
    data = TRUTH.inverse().apply(seen) + rng.normal(0.0, 0.03, seen.shape)
    m = match(RoomModel.from_points(ROOM), data)
    assert m is not None
    dt, dr = m.pose.distance_to(TRUTH)
    assert dt < 0.05 and dr < math.radians(1.0)
    assert m.matched_fraction > 0.95


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_match_does_not_depend_on_the_order_of_the_data_points(seed: int) -> None:
    model = RoomModel.from_points(ROOM)
    data = TRUTH.inverse().apply(ROOM)
    shuffled = data[np.random.default_rng(seed).permutation(len(data))]
    a, b = match(model, data), match(model, shuffled)
    assert a is not None and b is not None
    dt, dr = a.pose.distance_to(b.pose)
    assert dt < 1e-6 and dr < 1e-6
    assert a.matched_points == b.matched_points


@settings(max_examples=10, deadline=None)
@given(angle=st.floats(-math.pi, math.pi))
def test_match_follows_a_rotation_of_the_data_frame(angle: float) -> None:
    model = RoomModel.from_points(ROOM)
    data = TRUTH.inverse().apply(ROOM)
    turn = Pose2(0.0, 0.0, angle)  # new scan frame = old frame turned by -angle
    m = match(model, turn.apply(data))
    assert m is not None
    expected = TRUTH @ turn.inverse()
    dt, dr = m.pose.distance_to(expected)
    assert dt < 0.01 and dr < math.radians(0.1)


def test_decide_recognizes_the_right_room_with_its_pose() -> None:
    rng = np.random.default_rng(13)
    other = room(rng, width_m=9.0, depth_m=3.5)
    models = {1: RoomModel.from_points(other), 2: RoomModel.from_points(ROOM)}
    data = TRUTH.inverse().apply(ROOM) + rng.normal(0.0, 0.02, ROOM.shape)
    d = decide(models, data)
    assert d.outcome == "recognized"
    assert d.room_id == 2 and d.match is not None
    dt, dr = d.match.pose.distance_to(TRUTH)
    assert dt < 0.05 and dr < math.radians(1.0)
    assert len(d.discriminating) == 0


def test_decide_rejects_data_from_an_unknown_room() -> None:
    rng = np.random.default_rng(14)
    models = {1: RoomModel.from_points(ROOM)}
    unknown = room(rng, width_m=4.0, depth_m=9.0)
    d = decide(models, unknown)
    assert d.outcome == "unrecognized"
    assert d.room_id is None


def test_decide_calls_a_featureless_corridor_ambiguous() -> None:
    hall = corridor()
    models = {1: RoomModel.from_points(hall)}
    view = hall[np.abs(hall[:, 0] - 1.0) < 4.0]  # an 8 m stretch seen from x = 1
    d = decide(models, view - [1.0, 0.0])
    assert d.outcome == "ambiguous"
    assert d.room_id == 1
    assert len(d.discriminating) > 0


def test_decide_treats_two_models_of_the_same_place_as_one() -> None:
    rng = np.random.default_rng(15)
    room_from_other = Pose2(-2.0, 3.0, 0.7)
    copy = room_from_other.inverse().apply(ROOM)  # the same room in another frame
    models = {1: RoomModel.from_points(ROOM), 2: RoomModel.from_points(copy)}
    data = TRUTH.inverse().apply(ROOM) + rng.normal(0.0, 0.02, ROOM.shape)
    d = decide(models, data)
    assert d.outcome == "recognized"
    assert d.match is not None and d.room_id in (1, 2)
    truth = TRUTH if d.room_id == 1 else room_from_other.inverse() @ TRUTH
    dt, dr = d.match.pose.distance_to(truth)
    assert dt < 0.05 and dr < math.radians(1.0)


def test_decide_fits_only_the_rooms_the_index_keeps_in_lost_mode(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    rng = np.random.default_rng(16)
    models = {k: RoomModel.from_points(room(rng, width_m=5.0 + k, depth_m=4.0)) for k in range(5)}
    models[99] = RoomModel.from_points(ROOM)
    calls: list[tuple[int, int]] = []

    def spy(cands: Mapping[int, RoomModel], data: np.ndarray, *, keep: int) -> list[int]:
        calls.append((len(cands), keep))
        return [99, 0]

    monkeypatch.setattr(recognize, "prerank", spy)
    d = decide(models, TRUTH.inverse().apply(ROOM), prerank_keep=2)
    assert calls == [(6, 2)]
    assert d.outcome == "recognized" and d.room_id == 99
    assert {c.room_id for c in d.candidates} <= {99, 0}
    # with no more rooms than the index would keep, every room is fitted without it
    calls.clear()
    assert decide(models, TRUTH.inverse().apply(ROOM), prerank_keep=6).room_id == 99
    assert calls == []


def test_same_place_bars_are_the_fixed_ones_for_a_dense_view_and_lower_for_a_sparse_one() -> None:
    cfg = recognize.DEFAULT_RECOGNITION
    fixed = (cfg.threshold, cfg.same_place_view_agreement)
    # a laser view: 0.95 of 200 cells, 2 standard errors = 0.03: the duplicate finder's bars
    assert recognize._same_place_bars(cfg, 0.95, 200) == fixed
    # a stereo view: 0.75 of 30 cells, 2 standard errors = 0.16
    overlap, view = recognize._same_place_bars(cfg, 0.75, 30)
    assert overlap == pytest.approx(0.75 - 2.0 * math.sqrt(0.75 * 0.25 / 30))
    assert view == overlap


@given(
    share=st.floats(0.0, 1.0),
    n_cells=st.integers(1, 10_000),
    more=st.integers(0, 10_000),
)
def test_same_place_bars_never_exceed_the_fixed_ones_and_grow_with_the_view(
    share: float, n_cells: int, more: int
) -> None:
    cfg = recognize.DEFAULT_RECOGNITION
    overlap, view = recognize._same_place_bars(cfg, share, n_cells)
    assert overlap <= cfg.threshold and view <= cfg.same_place_view_agreement
    assert overlap <= share and view <= share
    bigger = recognize._same_place_bars(cfg, share, n_cells + more)
    assert bigger[0] >= overlap and bigger[1] >= view
