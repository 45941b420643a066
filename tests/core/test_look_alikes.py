"""Same place or only alike: the duplicate test at a transform, look-alikes found in advance,
decide's step 5 (a lost query must tell its room from the room's known look-alikes), and
decide with the map (steps 4 to 6)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roomrec_core import Pose2, RoomModel, decide
from roomrec_core.look_alikes import find_look_alikes, map_frames, overrule_same_place
from roomrec_core.same_place import LookAlike, RoomMap, SamePlace, same_place_at
from roomrec_core.tracking import EdgeTransform
from tests.core.test_recognize import ROOM, TRUTH, room

ELSEWHERE = Pose2(40.0, -25.0, 1.0)  # where the map puts the look-alike: far from the room


def _close(got: Pose2, want: Pose2, *, m: float = 0.05, deg: float = 1.0) -> bool:
    dt, dr = got.distance_to(want)
    return dt < m and dr < math.radians(deg)


def test_same_place_at_refines_the_transform_of_two_views_of_one_room() -> None:
    room_from_other = Pose2(-2.0, 3.0, 0.7)
    a = RoomModel.from_points(ROOM)
    b = RoomModel.from_points(room_from_other.inverse().apply(ROOM))
    nudged = room_from_other @ Pose2(0.1, -0.05, math.radians(1.5))
    refined = same_place_at(a, b, nudged)
    assert refined is not None and _close(refined, room_from_other)


def test_same_place_at_rejects_another_room_and_the_wrong_transform() -> None:
    a = RoomModel.from_points(ROOM)
    other = RoomModel.from_points(room(np.random.default_rng(21), width_m=9.0, depth_m=3.5))
    assert same_place_at(a, other, Pose2(0.0, 0.0, 0.0)) is None
    assert same_place_at(a, a, Pose2(0.0, 0.0, math.pi)) is None  # the room turned round


def test_decide_hands_two_models_of_one_place_to_the_merge_job() -> None:
    rng = np.random.default_rng(15)
    room_from_other = Pose2(-2.0, 3.0, 0.7)
    models = {
        1: RoomModel.from_points(ROOM),
        2: RoomModel.from_points(room_from_other.inverse().apply(ROOM)),
    }
    d = decide(models, TRUTH.inverse().apply(ROOM) + rng.normal(0.0, 0.02, ROOM.shape))
    assert d.outcome == "recognized"
    assert len(d.same_place) == 1
    pair = d.same_place[0]
    assert {pair.room_id, pair.other_id} == {1, 2} and pair.room_id == d.room_id
    want = room_from_other if pair.room_id == 1 else room_from_other.inverse()
    assert _close(pair.room_from_other, want)


def _symmetric_room() -> np.ndarray:
    """A room that looks the same turned 180 degrees about its centre."""
    half = ROOM[ROOM[:, 0] > 0.25]
    return np.concatenate((half, -half))


def test_a_room_that_looks_the_same_turned_round_is_its_own_look_alike() -> None:
    found = find_look_alikes({7: RoomModel.from_points(_symmetric_room())})
    assert 7 in found
    turned = [k for k in found[7] if k.room_id == 7]
    assert turned and any(_close(k.room_from_other, Pose2(0.0, 0.0, math.pi)) for k in turned)
    assert all(k.overlap >= 0.5 for k in found[7])
    assert find_look_alikes({7: RoomModel.from_points(ROOM)}) == {}  # no symmetry, none


def _furniture_room_1_lacks() -> np.ndarray:
    """Points in room 1's area (x from 1.9 to 3.3 m), none near one of its points."""
    gx, gy = np.meshgrid(np.arange(1.9, 3.3, 0.35), np.arange(-2.2, 2.21, 0.35))
    grid = np.column_stack((gx.ravel(), gy.ravel()))
    d = np.min(np.hypot(*(grid[:, None, :] - ROOM[None, :, :]).transpose(2, 0, 1)), axis=1)
    return grid[d > 0.3]


def _alike_pair(*, furniture: bool = False) -> tuple[dict[int, RoomModel], dict[int, Pose2], Pose2]:
    """Room 1 and room 2 look alike where room 2's model saw its place (room 1's points with
    x < 1.5 m, in another frame), and the map puts them far apart. With ``furniture``, room 2
    also has furniture room 1 lacks, where a query of the shared part does not look: then
    ``decide`` cannot call them one place without the map either."""
    two_from_one = Pose2(3.0, -1.0, 2.5)  # where room 2's points look like room 1's
    seen = ROOM[ROOM[:, 0] < 1.5]
    if furniture:
        seen = np.concatenate((seen, _furniture_room_1_lacks()))
    models = {
        1: RoomModel.from_points(ROOM),
        2: RoomModel.from_points(two_from_one.apply(seen)),
    }
    building_from_room = {1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE}
    return models, building_from_room, two_from_one


def test_the_map_tells_a_look_alike_from_the_same_place() -> None:
    models, building_from_room, two_from_one = _alike_pair()
    found = find_look_alikes(models, building_from_room=building_from_room)
    one_from_two = two_from_one.inverse()
    assert any(k.room_id == 2 and _close(k.room_from_other, one_from_two) for k in found[1])
    assert any(k.room_id == 1 and _close(k.room_from_other, two_from_one) for k in found[2])
    # where the map relates the two rooms as they fit, they are one place, not alike
    same_map = {1: Pose2(0.0, 0.0, 0.0), 2: two_from_one.inverse()}
    assert find_look_alikes(models, building_from_room=same_map) == {}


def test_a_query_that_cannot_tell_a_room_from_its_look_alike_is_ambiguous() -> None:
    models, _, two_from_one = _alike_pair(furniture=True)
    look_alikes = {1: (LookAlike(2, two_from_one.inverse(), 0.6),)}
    # the query sees the part both rooms have, and two cells more that only room 1 has
    query = TRUTH.inverse().apply(ROOM[ROOM[:, 0] < 2.0])
    plain = decide(models, query)
    assert plain.outcome == "recognized" and plain.room_id == 1  # room 2 fits less of it
    d = decide(models, query, look_alikes=look_alikes)
    assert d.outcome == "ambiguous" and d.room_id == 1
    assert len(d.discriminating) > 0


def test_a_query_that_sees_what_the_look_alike_lacks_is_recognized() -> None:
    models, building_from_room, two_from_one = _alike_pair()
    # room 2 lacks six pieces of room 1's furniture in its view: it should have seen them
    seen = ROOM[ROOM[:, 0] < 1.5]
    inside = np.abs(seen[:, 1]) < 1.8
    assert inside.sum() >= 10
    missing = np.flatnonzero(inside)[:6]
    models[2] = RoomModel.from_points(two_from_one.apply(np.delete(seen, missing, axis=0)))
    look_alikes = {1: (LookAlike(2, two_from_one.inverse(), 0.6),)}
    query = TRUTH.inverse().apply(seen)
    plain = decide({2: models[2]}, query)
    assert plain.outcome == "recognized"  # room 2 alone would take the query: a real rival
    d = decide(models, query, look_alikes=look_alikes)
    assert d.outcome == "recognized" and d.room_id == 1
    assert _close(d.match.pose if d.match else Pose2(0, 0, 0), TRUTH)


def test_look_alike_options_are_checked() -> None:
    with pytest.raises(ValueError):
        find_look_alikes({}, min_overlap=0.0)


def test_map_frames_puts_each_connected_map_in_one_frame() -> None:
    one_from_two, two_from_three = Pose2(4.0, 1.0, 0.5), Pose2(-2.0, 3.0, -1.0)
    edges = [
        EdgeTransform(1, 2, one_from_two),
        EdgeTransform(2, 3, two_from_three),
        EdgeTransform(7, 8, Pose2(1.0, 0.0, 0.0)),
    ]
    frames, map_of = map_frames(edges)
    assert map_of == {1: 1, 2: 1, 3: 1, 7: 7, 8: 7}
    assert _close(frames[1].inverse() @ frames[3], one_from_two @ two_from_three)
    assert _close(frames[7], Pose2(0.0, 0.0, 0.0))
    assert _close(frames[8], Pose2(1.0, 0.0, 0.0))  # 7 is its map's origin: 7_from_8


def test_rooms_of_two_maps_are_not_related_by_their_frames() -> None:
    """Copies of one room in two unlinked maps: the duplicate test decides (one place), while
    the same copies in one map far apart are look-alikes."""
    models = {1: RoomModel.from_points(ROOM), 2: RoomModel.from_points(ROOM)}
    frames = {1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE}
    assert find_look_alikes(models, building_from_room=frames, map_of={1: 1, 2: 2}) == {}
    found = find_look_alikes(models, building_from_room=frames, map_of={1: 1, 2: 1})
    assert any(k.room_id == 2 and _close(k.room_from_other, Pose2(0, 0, 0)) for k in found[1])


def test_the_map_overrules_the_same_place_test_of_decide() -> None:
    models = {1: RoomModel.from_points(ROOM), 2: RoomModel.from_points(ROOM)}
    query = TRUTH.inverse().apply(ROOM)
    plain = decide(models, query)
    assert plain.outcome == "recognized" and len(plain.same_place) == 1  # one place, it says
    apart = {1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE}  # the map: copies 47 m apart
    d = overrule_same_place(plain, query, models, apart)
    assert d.outcome == "ambiguous" and d.same_place == ()
    assert len(d.discriminating) == 0  # exact copies: nothing the robot sees tells them apart
    one = {1: Pose2(0.0, 0.0, 0.0), 2: Pose2(0.1, 0.0, 0.01)}  # the map agrees: one place
    assert overrule_same_place(plain, query, models, one) == plain
    assert overrule_same_place(plain, query, models, apart, {1: 1, 2: 2}) == plain  # unlinked
    assert overrule_same_place(plain, query, models, {}) == plain


def test_two_places_the_data_tells_apart_leave_the_recognition() -> None:
    """Room 2 lacks a wall room 1 has where the query looks: the sign test keeps room 1."""
    wall = ROOM[:, 1] < 0.3
    models = {1: RoomModel.from_points(ROOM), 2: RoomModel.from_points(ROOM[~wall])}
    query = TRUTH.inverse().apply(ROOM)
    plain = decide(models, query)
    assert plain.outcome == "recognized" and plain.room_id == 1
    with_pair = replace(plain, same_place=(SamePlace(1, 2, Pose2(0.0, 0.0, 0.0)),))
    apart = {1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE}
    assert overrule_same_place(with_pair, query, models, apart).outcome == "recognized"


def test_the_room_map_relates_rooms_of_one_connected_map() -> None:
    frames = {1: Pose2(0.0, 0.0, 0.0), 2: Pose2(2.0, 0.0, math.pi / 2), 3: ELSEWHERE}
    whole = RoomMap(frames)
    assert whole.related(1, 3) and not whole.related(1, 9)
    assert not RoomMap(frames, {1: 1, 2: 1, 3: 3}).related(1, 3)
    # a data set 1 m in front of room 1's origin is at room 2's origin, turned by -90 degrees
    one_from_data, two_from_data = Pose2(1.0, 0.0, 0.0), Pose2(-1.0, 0.0, -math.pi / 2)
    assert not whole.one_place(1, one_from_data, 2, two_from_data, 0.5, math.radians(5.0))
    two_from_data = Pose2(0.0, 1.0, -math.pi / 2)
    assert whole.one_place(1, one_from_data, 2, two_from_data, 0.5, math.radians(5.0))


def test_decide_with_the_map_keeps_copies_it_puts_apart_as_rivals() -> None:
    """Exact copies of one room: decide's own test calls them one place; the map says."""
    models = {1: RoomModel.from_points(ROOM), 2: RoomModel.from_points(ROOM)}
    query = TRUTH.inverse().apply(ROOM)
    apart = RoomMap({1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE})
    d = decide(models, query, room_map=apart)
    assert d.outcome == "ambiguous" and d.same_place == ()
    one = RoomMap({1: Pose2(0.0, 0.0, 0.0), 2: Pose2(0.1, 0.0, 0.01)})
    d = decide(models, query, room_map=one)
    assert d.outcome == "recognized" and len(d.same_place) == 1  # for the merge job to check
    unlinked = RoomMap({1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE}, {1: 1, 2: 2})
    d = decide(models, query, room_map=unlinked)
    assert d.outcome == "recognized" and len(d.same_place) == 1  # decide's own test


@pytest.mark.parametrize(("dropped", "outcome"), [(3, "ambiguous"), (6, "recognized")])
def test_a_known_look_alike_place_must_be_beaten_by_the_difference_of_two_shares(
    dropped: int, outcome: str
) -> None:
    """Room 2, which the map puts far away and the look-alikes relate to room 1, lacks a few of
    room 1's 49 points: 0.94 of the query against 1.0 is outside the plain margin of step 4
    (two standard errors of the winner's share) but within two of the difference; 0.88 is not."""
    models = {1: RoomModel.from_points(ROOM), 2: RoomModel.from_points(ROOM[dropped:])}
    query = TRUTH.inverse().apply(ROOM)
    look_alikes = {1: (LookAlike(2, Pose2(0.0, 0.0, 0.0), 0.9),)}
    apart = RoomMap({1: Pose2(0.0, 0.0, 0.0), 2: ELSEWHERE})
    assert decide(models, query, look_alikes=look_alikes).outcome == "recognized"
    assert decide(models, query, room_map=apart).outcome == "recognized"  # alike: not known
    d = decide(models, query, look_alikes=look_alikes, room_map=apart)
    assert d.outcome == outcome and d.room_id == 1
    assert (len(d.discriminating) > 0) == (outcome == "ambiguous")
