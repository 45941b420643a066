"""The building in one frame: every room placed by the map's measured edge transforms.

Each room has its own frame (that of the scan that founded it); a measured map edge says how
two of them relate (``a_from_b``). :func:`layout_rooms` picks, per connected part of the map,
a spanning tree of the measured edges that trusts the best-measured ones (most observations,
least uncertainty: Kruskal's algorithm over :func:`edge_cost`), places the part's lowest room
at its own frame and every other room by composing the tree's transforms from there. Parts
the measured edges do not connect (an unmeasured edge, a room on its own) cannot be related:
they are set beside one another in rows, none overlapping another, the largest part first.

The answer maps each room id to ``building_from_room``: a room point ``p`` is drawn at
``building_from_room.apply(p)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from roomrec_core.geometry import Pose2

# The extent of a room with no points: a 1 m square round its origin.
EMPTY_EXTENT = (-0.5, -0.5, 0.5, 0.5)
# Uncertainty assumed for an edge that does not say its own, metres.
UNKNOWN_SIGMA_M = 1.0

Extent = tuple[float, float, float, float]


@dataclass(frozen=True)
class MeasuredEdge:
    """A map edge whose transform is measured: ``a_from_b`` maps room ``b``'s frame into
    room ``a``'s, from ``observations`` crossings, with uncertainty ``sigma_m`` (metres)."""

    a: int
    b: int
    a_from_b: Pose2
    observations: int = 1
    sigma_m: float | None = None


def edge_cost(edge: MeasuredEdge) -> float:
    """How little an edge is trusted: the standard error of its mean translation,
    ``sigma_m / sqrt(observations)`` (lower is better)."""
    sigma = edge.sigma_m if edge.sigma_m is not None and edge.sigma_m > 0 else UNKNOWN_SIGMA_M
    return sigma / math.sqrt(max(edge.observations, 1))


class _Parts:
    """Union-find over room ids."""

    def __init__(self, ids: Iterable[int]) -> None:
        self.parent = {i: i for i in ids}

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, a: int, b: int) -> bool:
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.parent[max(ra, rb)] = min(ra, rb)
        return True


def spanning_forest(room_ids: Iterable[int], edges: Iterable[MeasuredEdge]) -> list[MeasuredEdge]:
    """The measured edges of a minimum-cost spanning forest over ``room_ids`` (Kruskal, by
    :func:`edge_cost`, ties by room ids); edges naming other rooms or one room twice are
    left out."""
    ids = set(room_ids)
    usable = [e for e in edges if e.a != e.b and e.a in ids and e.b in ids]
    usable.sort(key=lambda e: (edge_cost(e), min(e.a, e.b), max(e.a, e.b)))
    parts = _Parts(ids)
    return [e for e in usable if parts.join(e.a, e.b)]


def _place_tree(root: int, tree: Sequence[MeasuredEdge]) -> dict[int, Pose2]:
    """``root_from_room`` of every room reached from ``root`` along ``tree``."""
    adjacent: dict[int, list[tuple[int, Pose2]]] = {}
    for e in tree:
        adjacent.setdefault(e.a, []).append((e.b, e.a_from_b))
        adjacent.setdefault(e.b, []).append((e.a, e.a_from_b.inverse()))
    placed = {root: Pose2.identity()}
    todo = [root]
    while todo:
        here = todo.pop()
        for other, here_from_other in adjacent.get(here, []):
            if other not in placed:
                placed[other] = placed[here] @ here_from_other
                todo.append(other)
    return placed


def _bounds(poses: Mapping[int, Pose2], extents: Mapping[int, Extent]) -> Extent:
    """The axis-aligned box (building frame) round the placed rooms' extents."""
    ids = list(poses)
    box = np.array([extents.get(rid, EMPTY_EXTENT) for rid in ids], dtype=np.float64)
    corners = np.stack([box[:, [0, 1]], box[:, [2, 1]], box[:, [2, 3]], box[:, [0, 3]]], axis=1)
    theta = np.array([poses[rid].theta for rid in ids])[:, None]
    shift = np.array([[poses[rid].x, poses[rid].y] for rid in ids])
    c, s = np.cos(theta), np.sin(theta)
    x = c * corners[..., 0] - s * corners[..., 1] + shift[:, None, 0]
    y = s * corners[..., 0] + c * corners[..., 1] + shift[:, None, 1]
    return float(x.min()), float(y.min()), float(x.max()), float(y.max())


def _shelves(boxes: Sequence[Extent], gap_m: float) -> list[tuple[float, float]]:
    """Shifts ``(dx, dy)`` that set ``boxes`` beside the first one, ``gap_m`` apart: below it
    in rows (left to right) when it is wider than deep, else right of it in columns (top to
    bottom); a row or column about as long as the boxes' total area is deep."""
    first = boxes[0]
    area = sum((b[2] - b[0] + gap_m) * (b[3] - b[1] + gap_m) for b in boxes)
    if first[2] - first[0] >= first[3] - first[1]:
        return _rows(boxes, gap_m, max(first[2] - first[0], math.sqrt(area)))
    # columns are rows of the boxes mirrored about the diagonal y = -x
    mirrored = [(-b[3], -b[2], -b[1], -b[0]) for b in boxes]
    return [
        (-dy, -dx) for dx, dy in _rows(mirrored, gap_m, max(first[3] - first[1], math.sqrt(area)))
    ]


def _rows(boxes: Sequence[Extent], gap_m: float, row_width: float) -> list[tuple[float, float]]:
    """Shifts that set ``boxes[1:]`` in rows of at most ``row_width`` below ``boxes[0]``."""
    first = boxes[0]
    shifts = [(0.0, 0.0)]
    left, x, top, row_depth = first[0], first[0], first[1] - gap_m, 0.0
    for b in boxes[1:]:
        w, h = b[2] - b[0], b[3] - b[1]
        if x > left and x + w > left + row_width:
            x, top, row_depth = left, top - row_depth - gap_m, 0.0
        shifts.append((x - b[0], top - b[3]))
        x += w + gap_m
        row_depth = max(row_depth, h)
    return shifts


def layout_rooms(
    room_ids: Iterable[int],
    edges: Iterable[MeasuredEdge],
    *,
    extents: Mapping[int, Extent] | None = None,
    gap_m: float = 2.0,
) -> dict[int, Pose2]:
    """Place every room in one building frame.

    Parameters
    ----------
    room_ids : iterable of int
        The rooms to place.
    edges : iterable of MeasuredEdge
        The map's measured edges (edges without a transform are not passed).
    extents : mapping of int to (x_min, y_min, x_max, y_max), optional
        Each room's extent in its own frame, metres (its model points' box); a room without
        one is taken as :data:`EMPTY_EXTENT`.
    gap_m : float
        Space left between parts the edges do not connect, metres.

    Returns
    -------
    dict of int to Pose2
        ``building_from_room`` of every room. The lowest room of the largest connected part
        is at the identity; within a part the poses follow the spanning tree's transforms;
        parts are set side by side without overlap of their extents' boxes.
    """
    if not (math.isfinite(gap_m) and gap_m >= 0):
        raise ValueError(f"gap_m must be a distance of 0 m or more, got {gap_m}")
    ids = sorted(set(room_ids))
    if not ids:
        return {}
    boxes = extents or {}
    tree = spanning_forest(ids, edges)
    # Step 1: the connected parts, each placed from its lowest room.
    parts = _Parts(ids)
    for e in tree:
        parts.join(e.a, e.b)
    members: dict[int, list[MeasuredEdge]] = {parts.find(i): [] for i in ids}
    for e in tree:
        members[parts.find(e.a)].append(e)
    placed = [_place_tree(root, members[root]) for root in sorted(members)]
    # Step 2: the largest part first, then by lowest room; each part shifted into its row.
    placed.sort(key=lambda poses: (-len(poses), min(poses)))
    shifts = _shelves([_bounds(poses, boxes) for poses in placed], gap_m)
    out: dict[int, Pose2] = {}
    for poses, (dx, dy) in zip(placed, shifts, strict=True):
        shift = Pose2(dx, dy, 0.0)
        out.update({rid: shift @ p for rid, p in poses.items()})
    return dict(sorted(out.items()))
