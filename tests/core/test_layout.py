"""The building layout: rooms placed in one frame from the map's measured edge transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.geometry import Pose2
from roomrec_core.layout import EMPTY_EXTENT, MeasuredEdge, layout_rooms, spanning_forest

# The truth: building_from_room of four rooms of one building.
TRUTH = {
    1: Pose2(0.0, 0.0, 0.0),
    2: Pose2(6.0, 1.0, math.radians(30)),
    3: Pose2(6.5, 9.0, math.radians(-100)),
    4: Pose2(-4.0, 7.0, math.radians(170)),
}


def measured(a: int, b: int, *, truth: dict[int, Pose2] = TRUTH, **kw: float) -> MeasuredEdge:
    """The edge a->b whose transform is what the truth says."""
    return MeasuredEdge(a, b, truth[a].inverse() @ truth[b], **kw)  # type: ignore[arg-type]


def assert_pose_close(got: Pose2, want: Pose2) -> None:
    assert_allclose([got.x, got.y], [want.x, want.y], atol=1e-9)
    assert abs(math.remainder(got.theta - want.theta, 2 * math.pi)) < 1e-9


def test_a_chain_of_measured_edges_recovers_the_building_frame() -> None:
    edges = [measured(1, 2), measured(2, 3), measured(3, 4)]
    placed = layout_rooms(TRUTH, edges)
    assert sorted(placed) == [1, 2, 3, 4]
    for rid, want in TRUTH.items():
        assert_pose_close(placed[rid], want)


def test_edges_work_in_either_direction() -> None:
    edges = [measured(2, 1), measured(3, 2), measured(4, 3)]  # every edge stored b->a
    placed = layout_rooms(TRUTH, edges)
    for rid, want in TRUTH.items():
        assert_pose_close(placed[rid], want)


def test_the_better_measured_edge_wins_over_a_contradicting_one() -> None:
    wrong = {**TRUTH, 3: Pose2(20.0, -5.0, 1.0)}
    good = [
        measured(1, 2, observations=9, sigma_m=0.05),
        measured(2, 3, observations=4, sigma_m=0.2),
    ]
    # the direct edge 1-3 closes a cycle: it disagrees and is measured once, with more doubt
    bad = measured(1, 3, truth=wrong, observations=1, sigma_m=0.5)
    placed = layout_rooms([1, 2, 3], [bad, *good])
    assert_pose_close(placed[3], TRUTH[3])
    assert spanning_forest([1, 2, 3], [bad, *good]) == good
    # measured more often and more tightly, it is the one trusted instead
    trusted = measured(1, 3, truth=wrong, observations=50, sigma_m=0.01)
    assert_pose_close(layout_rooms([1, 2, 3], [trusted, *good])[3], wrong[3])


def test_edges_to_unknown_rooms_and_self_loops_are_left_out() -> None:
    edges = [measured(1, 2), MeasuredEdge(2, 9, Pose2(1.0, 0.0, 0.0)), MeasuredEdge(1, 1, Pose2())]
    assert spanning_forest([1, 2], edges) == [edges[0]]
    assert sorted(layout_rooms([1, 2], edges)) == [1, 2]


def test_no_rooms_no_layout_and_a_negative_gap_is_refused() -> None:
    assert layout_rooms([], []) == {}
    with pytest.raises(ValueError, match="gap_m"):
        layout_rooms([1], [], gap_m=-1.0)


def _boxes(placed: dict[int, Pose2], extents: dict[int, tuple[float, float, float, float]]):
    out = {}
    for rid, p in placed.items():
        x0, y0, x1, y1 = extents.get(rid, EMPTY_EXTENT)
        c = p.apply([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        out[rid] = (*c.min(axis=0), *c.max(axis=0))
    return out


def _overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_unconnected_parts_are_set_side_by_side_without_overlap() -> None:
    extents = {1: (-1.0, -1.0, 5.0, 4.0), 2: (0.0, 0.0, 3.0, 3.0), 5: (-2.0, -2.0, 2.0, 2.0)}
    placed = layout_rooms([1, 2, 5, 6, 7], [measured(1, 2)], extents=extents, gap_m=1.0)
    # the connected part keeps its frame (its lowest room at the identity)
    assert_pose_close(placed[1], Pose2())
    assert_pose_close(placed[2], TRUTH[2])
    boxes = _boxes(placed, extents)
    part = (
        min(boxes[1][0], boxes[2][0]),
        min(boxes[1][1], boxes[2][1]),
        max(boxes[1][2], boxes[2][2]),
        max(boxes[1][3], boxes[2][3]),
    )
    singles = [boxes[5], boxes[6], boxes[7]]
    assert not any(_overlap(part, b) for b in singles)
    assert not any(_overlap(a, b) for i, a in enumerate(singles) for b in singles[i + 1 :])
    # the unconnected rooms only move, they do not turn
    assert all(placed[r].theta == 0.0 for r in (5, 6, 7))


@st.composite
def buildings(draw: st.DrawFn):
    n = draw(st.integers(1, 12))
    ids = draw(st.lists(st.integers(1, 1000), min_size=n, max_size=n, unique=True))
    finite = st.floats(-30, 30)
    truth = {i: Pose2(draw(finite), draw(finite), draw(st.floats(-3.1, 3.1))) for i in ids}
    extents = {}
    for i in ids:
        x0, y0 = draw(finite), draw(finite)
        extents[i] = (x0, y0, x0 + draw(st.floats(0.1, 15)), y0 + draw(st.floats(0.1, 15)))
    pairs = draw(st.lists(st.tuples(st.sampled_from(ids), st.sampled_from(ids)), max_size=15))
    edges = [measured(a, b, truth=truth) for a, b in pairs if a != b]
    return ids, truth, extents, edges


def _parts(ids: list[int], edges: list[MeasuredEdge]) -> dict[int, int]:
    """Room -> the lowest room of its connected part (a flood fill, independent of the
    layout's own union-find)."""
    part: dict[int, int] = {}
    for start in sorted(ids):
        if start in part:
            continue
        todo = [start]
        while todo:
            here = todo.pop()
            if here in part:
                continue
            part[here] = start
            todo += [e.b for e in edges if e.a == here] + [e.a for e in edges if e.b == here]
    return part


@settings(max_examples=60, deadline=None)
@given(buildings(), st.randoms(use_true_random=False))
def test_rooms_of_different_parts_never_overlap_and_edge_order_does_not_matter(
    building, random
) -> None:
    ids, truth, extents, edges = building
    placed = layout_rooms(ids, edges, extents=extents)
    assert sorted(placed) == sorted(ids)
    shuffled = list(edges)
    random.shuffle(shuffled)
    again = layout_rooms(reversed(ids), shuffled, extents=extents)
    for rid in ids:
        assert_pose_close(again[rid], placed[rid])
    # within a part the relative poses are the truth's (consistent edges)
    for e in spanning_forest(ids, edges):
        assert_pose_close(placed[e.a].inverse() @ placed[e.b], e.a_from_b)
    # rooms of different parts: their boxes are apart
    part = _parts(ids, edges)
    boxes = _boxes(placed, extents)
    for a in ids:
        for b in ids:
            if a < b and part[a] != part[b]:
                assert not _overlap(boxes[a], boxes[b]), (a, b)
    assert np.isfinite([p.x for p in placed.values()]).all()
