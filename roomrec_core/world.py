"""The topological map (memo, Section 7): rooms, their connections, and which to search.

Given the robot's current estimate of where it is, only that room and its neighbours
are compared with the data; when the robot is lost, every room is. Connections are
learned: consecutive recognitions of one robot in two different rooms add an edge.
Edges are undirected and stored normalized as ``(smaller_id, larger_id)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

Searched = Literal["hint", "all"]


def normalize_edge(a: int, b: int) -> tuple[int, int]:
    """The undirected edge between rooms ``a`` and ``b`` as ``(min, max)``."""
    if a == b:
        raise ValueError(f"an edge joins two different rooms, got {a} twice")
    return (a, b) if a < b else (b, a)


def neighbours(edges: Iterable[tuple[int, int]], room_id: int) -> set[int]:
    """The rooms connected to ``room_id`` by an edge (in either direction), without itself."""
    out: set[int] = set()
    for a, b in edges:
        if a == room_id and b != room_id:
            out.add(b)
        elif b == room_id and a != room_id:
            out.add(a)
    return out


def rooms_to_search(
    *,
    hint_room_id: int | None,
    all_room_ids: Iterable[int],
    edges: Iterable[tuple[int, int]],
) -> tuple[list[int], Searched]:
    """The candidate rooms for a scan, and how they were chosen.

    Parameters
    ----------
    hint_room_id : int or None
        The room the robot is believed to be in; ``None`` when it is lost.
    all_room_ids : iterable of int
        Every known room.
    edges : iterable of (int, int)
        The map's connections.

    Returns
    -------
    rooms : list of int
        With a known hint: the hinted room first, then its neighbours (ascending),
        restricted to known rooms. Otherwise every room, ascending.
    searched : {"hint", "all"}
        ``"hint"`` for the hinted neighbourhood; ``"all"`` when lost, or when the hinted
        room is not among ``all_room_ids`` (e.g. deleted), which is the same as lost.
    """
    known = sorted(set(all_room_ids))
    if hint_room_id is None or hint_room_id not in known:
        return known, "all"
    known_set = set(known)
    near = sorted(neighbours(edges, hint_room_id) & known_set)
    return [hint_room_id, *near], "hint"


def transition_edge(previous_room_id: int | None, new_room_id: int) -> tuple[int, int] | None:
    """The edge a robot traversed between two consecutive recognitions.

    Returns ``None`` when there is no previous room or the robot stayed in the same
    room, else the normalized undirected edge ``(min, max)``.
    """
    if previous_room_id is None or previous_room_id == new_room_id:
        return None
    return normalize_edge(previous_room_id, new_room_id)


@dataclass(frozen=True)
class WorldMap:
    """An immutable topological map: room ids and undirected, normalized edges."""

    room_ids: frozenset[int] = field(default_factory=frozenset)
    edges: frozenset[tuple[int, int]] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        edges = frozenset(normalize_edge(a, b) for a, b in self.edges)
        unknown = {r for e in edges for r in e} - set(self.room_ids)
        if unknown:
            raise ValueError(
                f"edges name rooms {sorted(unknown)} that are not in room_ids; add those rooms"
            )
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "room_ids", frozenset(self.room_ids))

    def neighbours(self, room_id: int) -> set[int]:
        return neighbours(self.edges, room_id)

    def rooms_to_search(self, hint_room_id: int | None) -> tuple[list[int], Searched]:
        return rooms_to_search(
            hint_room_id=hint_room_id, all_room_ids=self.room_ids, edges=self.edges
        )

    def with_transition(self, previous_room_id: int | None, new_room_id: int) -> WorldMap:
        """The map after a robot moved from ``previous_room_id`` to ``new_room_id``."""
        rooms = self.room_ids | {new_room_id}
        edge = transition_edge(previous_room_id, new_room_id)
        if edge is None:
            return WorldMap(rooms, self.edges)
        return WorldMap(rooms | set(edge), self.edges | {edge})
