"""Models of the same place are found, with the transform between them, and merged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roomrec_core.duplicates import DuplicatePair, check_pair, find_duplicates, merge_duplicate
from roomrec_core.geometry import Pose2
from roomrec_core.model import RoomModel
from roomrec_core.sim import SimRoom, make_room, random_pose_in, scan


def _view(room: SimRoom, pose: Pose2, rng: np.random.Generator) -> RoomModel:
    return RoomModel.from_points(scan(room, pose, rng, hallucinations=0.0, blind_spot_prob=0.0))


@pytest.fixture(scope="module")
def rooms() -> list[SimRoom]:
    rng = np.random.default_rng(11)
    return [
        make_room(rng, width_m=7.0, depth_m=5.0),
        make_room(rng, width_m=4.5, depth_m=6.5, shape="L"),
        make_room(rng, width_m=9.0, depth_m=3.5),
    ]


def _expected(pair: DuplicatePair, poses: dict[int, Pose2]) -> Pose2:
    """survivor_from_absorbed from the true room_from_scan poses of the two models."""
    return poses[pair.survivor_id].inverse() @ poses[pair.absorbed_id]


def _assert_pose_close(got: Pose2, want: Pose2) -> None:
    np.testing.assert_allclose([got.x, got.y], [want.x, want.y], atol=0.05)
    assert abs(math.remainder(got.theta - want.theta, 2 * math.pi)) < math.radians(1.0)


def test_two_views_of_one_room_are_found_with_their_transform(rooms) -> None:
    rng = np.random.default_rng(1)
    poses = {3: Pose2(2.5, 2.0, 0.4), 8: Pose2(3.5, 2.6, -2.0)}
    models = {i: _view(rooms[0], p, rng) for i, p in poses.items()}
    pairs = find_duplicates(models)
    assert len(pairs) == 1
    pair = pairs[0]
    assert {pair.survivor_id, pair.absorbed_id} == {3, 8}
    _assert_pose_close(pair.survivor_from_absorbed, _expected(pair, poses))
    assert 0.7 <= pair.overlap <= 1.0


def test_survivor_is_the_heavier_model_then_the_older(rooms) -> None:
    rng = np.random.default_rng(2)
    a = _view(rooms[0], Pose2(2.5, 2.0, 0.0), rng)
    heavy = RoomModel(a.points_xy, a.weights * 3.0)
    light = _view(rooms[0], Pose2(3.0, 2.5, 1.0), rng)
    pair = check_pair(1, light, 2, heavy)
    assert pair is not None and (pair.survivor_id, pair.absorbed_id) == (2, 1)
    twin = check_pair(7, a, 4, a)
    assert twin is not None and (twin.survivor_id, twin.absorbed_id) == (4, 7)
    _assert_pose_close(twin.survivor_from_absorbed, Pose2.identity())


def test_different_rooms_are_not_duplicates(rooms) -> None:
    rng = np.random.default_rng(3)
    models = {
        n: _view(room, random_pose_in(room, rng, clearance_m=0.8), rng)
        for n, room in enumerate(rooms)
    }
    assert find_duplicates(models) == []


def test_three_models_with_one_duplicate_pair_give_exactly_that_pair(rooms) -> None:
    rng = np.random.default_rng(4)
    poses = {10: Pose2(3.0, 2.0, 0.3), 11: Pose2(3.8, 2.6, 2.5)}
    models = {i: _view(rooms[0], p, rng) for i, p in poses.items()}
    models[12] = _view(rooms[2], Pose2(4.0, 1.7, 0.0), rng)
    pairs = find_duplicates(models)
    assert [{p.survivor_id, p.absorbed_id} for p in pairs] == [{10, 11}]
    _assert_pose_close(pairs[0].survivor_from_absorbed, _expected(pairs[0], poses))


def test_a_room_is_merged_at_most_once_per_call(rooms) -> None:
    rng = np.random.default_rng(5)
    poses = {1: Pose2(2.5, 2.0, 0.0), 2: Pose2(3.0, 2.4, 1.0), 3: Pose2(3.6, 2.1, -1.5)}
    models = {i: _view(rooms[0], p, rng) for i, p in poses.items()}
    pairs = find_duplicates(models)
    assert len(pairs) == 1
    ids = [pairs[0].survivor_id, pairs[0].absorbed_id]
    assert len(set(ids)) == 2


def test_with_many_rooms_the_index_proposes_the_candidates(rooms) -> None:
    rng = np.random.default_rng(6)
    poses = {40: Pose2(2.2, 3.0, 0.2), 41: Pose2(3.1, 2.4, -0.9)}
    models = {i: _view(rooms[0], p, rng) for i, p in poses.items()}
    for n in range(6):
        room = make_room(rng, width_m=4.0 + n, depth_m=3.5 + 0.5 * n)
        models[n] = _view(room, random_pose_in(room, rng, clearance_m=0.8), rng)
    pairs = find_duplicates(models, all_pairs_up_to=3, candidates_per_room=2)
    assert [{p.survivor_id, p.absorbed_id} for p in pairs] == [{40, 41}]
    _assert_pose_close(pairs[0].survivor_from_absorbed, _expected(pairs[0], poses))


def test_merge_brings_the_absorbed_model_into_the_survivor_frame(rooms) -> None:
    rng = np.random.default_rng(7)
    survivor = _view(rooms[0], Pose2(2.5, 2.0, 0.0), rng)
    moved = Pose2(-1.0, 4.0, 2.0)  # absorbed = the same points in another frame
    absorbed = RoomModel(moved.apply(survivor.points_xy), np.ones(len(survivor)))
    pair = check_pair(1, survivor, 2, absorbed)
    assert pair is not None and pair.survivor_id == 1
    _assert_pose_close(pair.survivor_from_absorbed, moved.inverse())
    merged = merge_duplicate(survivor, absorbed, pair)
    assert len(merged) == len(survivor)
    np.testing.assert_allclose(merged.weights, 2.0)
    np.testing.assert_allclose(merged.points_xy, survivor.points_xy, atol=0.02)


def test_bad_options_are_rejected() -> None:
    with pytest.raises(ValueError, match="threshold"):
        find_duplicates({}, threshold=0.0)
    with pytest.raises(ValueError, match="candidates_per_room"):
        find_duplicates({}, candidates_per_room=0)
    assert find_duplicates({}) == []
