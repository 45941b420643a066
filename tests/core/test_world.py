"""The topological map: neighbours, which rooms to search, learned transitions."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from roomrec_core.world import (
    WorldMap,
    neighbours,
    normalize_edge,
    rooms_to_search,
    transition_edge,
)

# A corridor 1 with rooms 2, 3, 4 off it; room 5 off room 4; room 6 unconnected.
EDGES = [(1, 2), (3, 1), (1, 4), (4, 5)]
ROOMS = [1, 2, 3, 4, 5, 6]


def test_neighbours_follow_edges_in_both_directions() -> None:
    assert neighbours(EDGES, 1) == {2, 3, 4}
    assert neighbours(EDGES, 4) == {1, 5}
    assert neighbours(EDGES, 6) == set()


def test_hint_searches_the_hinted_room_first_then_its_neighbours() -> None:
    assert rooms_to_search(hint_room_id=4, all_room_ids=ROOMS, edges=EDGES) == ([4, 1, 5], "hint")
    assert rooms_to_search(hint_room_id=6, all_room_ids=ROOMS, edges=EDGES) == ([6], "hint")


def test_lost_robot_searches_every_room() -> None:
    assert rooms_to_search(hint_room_id=None, all_room_ids=ROOMS, edges=EDGES) == (ROOMS, "all")


def test_hint_to_an_unknown_room_is_treated_as_lost() -> None:
    rooms, searched = rooms_to_search(hint_room_id=99, all_room_ids=ROOMS, edges=EDGES)
    assert (rooms, searched) == (ROOMS, "all")


def test_neighbours_that_are_no_longer_known_rooms_are_not_searched() -> None:
    rooms, _ = rooms_to_search(hint_room_id=1, all_room_ids=[1, 2, 4], edges=EDGES)
    assert rooms == [1, 2, 4]


def test_transition_edge_is_recorded_only_when_the_room_changes() -> None:
    assert transition_edge(None, 3) is None
    assert transition_edge(3, 3) is None
    assert transition_edge(5, 2) == (2, 5)
    assert transition_edge(2, 5) == (2, 5)


@given(st.integers(), st.integers())
def test_transition_edges_are_undirected(a: int, b: int) -> None:
    if a == b:
        assert transition_edge(a, b) is None
    else:
        assert transition_edge(a, b) == transition_edge(b, a) == (min(a, b), max(a, b))


def test_normalize_edge_rejects_a_self_loop() -> None:
    with pytest.raises(ValueError, match="two different rooms"):
        normalize_edge(3, 3)


def test_world_map_learns_connections_from_consecutive_recognitions() -> None:
    world = WorldMap(frozenset({1}))
    for prev, new in [(None, 1), (1, 1), (1, 2), (2, 3), (3, 2), (2, 1)]:
        world = world.with_transition(prev, new)
    assert world.edges == {(1, 2), (2, 3)}
    assert world.rooms_to_search(2) == ([2, 1, 3], "hint")
    assert world.rooms_to_search(None) == ([1, 2, 3], "all")


def test_world_map_rejects_edges_to_unknown_rooms() -> None:
    with pytest.raises(ValueError, match="not in room_ids"):
        WorldMap(frozenset({1}), frozenset({(1, 2)}))
