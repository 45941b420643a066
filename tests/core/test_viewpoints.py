"""What a model could have seen: its viewpoints, the observed region, the viewpoint-aware share."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.model import RoomModel, merge_models, merge_scan
from roomrec_core.recognize import Match, viewpoint_scored
from roomrec_core.viewpoints import comparable_mask


def _square_walls(half_m: float = 3.0, step_m: float = 0.6) -> FloatArray:
    """Points every ``step_m`` along the walls of a square centred on the origin."""
    s = np.arange(-half_m, half_m, step_m)
    edge = np.full_like(s, half_m)
    return np.concatenate(
        [
            np.column_stack([s, -edge]),
            np.column_stack([edge, s]),
            np.column_stack([-s, edge]),
            np.column_stack([-edge, -s]),
        ]
    )


def test_points_inside_the_walls_are_comparable_and_points_beyond_are_not() -> None:
    walls = _square_walls()
    data = np.array([[0.5, 0.5], [2.9, 0.0], [3.2, 0.1], [5.0, 0.0], [0.0, -6.0]])
    got = comparable_mask(walls, np.zeros((1, 2)), data, margin_m=0.3)
    assert got.tolist() == [True, True, True, False, False]


def test_what_lies_behind_a_cabinet_is_not_comparable_from_where_the_model_stood() -> None:
    cabinet = np.array([[1.0, -0.3], [1.0, 0.0], [1.0, 0.3]])  # its front face, seen from 0
    model = np.vstack([_square_walls(), cabinet])
    behind, beside = np.array([[2.8, 0.0]]), np.array([[0.0, 2.8]])
    assert not comparable_mask(model, np.zeros((1, 2)), behind, margin_m=0.3)[0]
    assert comparable_mask(model, np.zeros((1, 2)), beside, margin_m=0.3)[0]
    # a second viewpoint that sees past the cabinet makes it comparable
    views = np.array([[0.0, 0.0], [2.0, 2.0]])
    assert comparable_mask(model, views, behind, margin_m=0.3)[0]


@settings(max_examples=30, deadline=None)
@given(theta=st.floats(-math.pi, math.pi), x=st.floats(-5, 5), y=st.floats(-5, 5))
def test_the_observed_region_moves_with_the_frame(theta: float, x: float, y: float) -> None:
    rng = np.random.default_rng(3)
    walls = _square_walls()
    data = rng.uniform(-4.0, 4.0, size=(40, 2))
    pose = Pose2(x, y, theta)
    here = comparable_mask(walls, np.zeros((1, 2)), data, margin_m=0.3)
    there = comparable_mask(
        pose.apply(walls), pose.apply(np.zeros((1, 2))), pose.apply(data), margin_m=0.3
    )
    # bearings on the same sorted order: only points on the region's edge may differ
    assert np.mean(here == there) >= 0.95


def test_a_new_model_knows_its_viewpoint_only_when_told() -> None:
    pts = _square_walls()
    assert len(RoomModel.from_points(pts).viewpoints_xy) == 0
    assert_allclose(RoomModel.from_points(pts, viewpoint_xy=(0.0, 0.0)).viewpoints_xy, [[0, 0]])


def test_merging_a_scan_adds_its_spot_in_the_room_frame_once() -> None:
    pts = _square_walls()
    model = RoomModel.from_points(pts, viewpoint_xy=(0.0, 0.0))
    room_from_scan = Pose2(1.5, -0.5, 0.3)
    scan_pts = room_from_scan.inverse().apply(pts)
    merged = merge_scan(model, scan_pts, room_from_scan, now_s=1.0)
    assert_allclose(merged.viewpoints_xy, [[0.0, 0.0], [1.5, -0.5]])
    again = merge_scan(merged, scan_pts, room_from_scan, now_s=2.0)
    assert len(again.viewpoints_xy) == 2
    # a model stored before viewpoints were kept does not learn a partial set
    legacy = RoomModel.from_points(pts)
    assert len(merge_scan(legacy, scan_pts, room_from_scan, now_s=1.0).viewpoints_xy) == 0


def test_merging_models_brings_the_absorbed_viewpoints_into_the_survivor_frame() -> None:
    pts = _square_walls()
    survivor = RoomModel.from_points(pts, viewpoint_xy=(0.0, 0.0))
    survivor_from_absorbed = Pose2(2.0, 1.0, math.pi / 2)
    absorbed = RoomModel.from_points(
        survivor_from_absorbed.inverse().apply(pts), viewpoint_xy=(0.0, 0.0)
    )
    merged = merge_models(survivor, absorbed, survivor_from_absorbed)
    assert_allclose(merged.viewpoints_xy, [[0.0, 0.0], [2.0, 1.0]])
    assert len(merge_models(survivor, RoomModel.from_points(pts), Pose2()).viewpoints_xy) == 0


def _match_at_identity(n_data: int) -> Match:
    return Match(Pose2(), 0.0, 0, n_data, 0.0)


def test_data_the_model_could_not_have_seen_does_not_count_against_it() -> None:
    walls = _square_walls()
    model = RoomModel.from_points(walls, viewpoint_xy=(0.0, 0.0))
    # the data: most of the walls, and features farther east than the model saw anything
    beyond = np.column_stack([np.full(12, 6.0), np.linspace(-1.5, 1.5, 12)])
    data = np.vstack([walls[:32], beyond])
    plain = _match_at_identity(len(data))
    scored = viewpoint_scored(model, plain, data, radius_m=0.3)
    # comparable: the 32 data points the model could have seen, and all 40 model points (the
    # data stood in the middle); matched: those 32, and 32 of the model's (the data missed
    # most of the west wall): 64 of 72, where the memo's share is 32 of 44
    assert scored.comparable_points == 32 + 40
    assert scored.matched_fraction == 64 / 72
    legacy = RoomModel.from_points(walls)
    assert viewpoint_scored(legacy, plain, data, radius_m=0.3) is plain


def test_data_beyond_a_wall_the_model_saw_counts_against_it() -> None:
    walls = _square_walls()
    behind_wall = np.column_stack([np.full(5, 3.6), np.linspace(-0.6, 0.6, 5)])
    got = comparable_mask(walls, np.zeros((1, 2)), behind_wall, margin_m=0.3)
    assert got.all()  # within the model's range, behind a surface it saw: a contradiction


def test_a_model_the_data_contradicts_where_it_looked_is_not_rescued() -> None:
    walls = _square_walls()
    model = RoomModel.from_points(walls, viewpoint_xy=(0.0, 0.0))
    # data that sees only the east half of the model's walls, and nothing of the west half
    # although it stands in the middle: the west wall points are in its region, unmatched
    east = walls[walls[:, 0] > 0.0]
    scored = viewpoint_scored(model, _match_at_identity(len(east)), east, radius_m=0.3)
    assert scored.matched_fraction < 0.7


def test_too_little_comparable_data_keeps_the_share_over_all_of_it() -> None:
    walls = _square_walls()
    model = RoomModel.from_points(walls, viewpoint_xy=(0.0, 0.0))
    far = np.random.default_rng(0).uniform(10.0, 14.0, size=(30, 2))
    data = np.vstack([walls[:5], far])
    plain = _match_at_identity(len(data))
    assert viewpoint_scored(model, plain, data, radius_m=0.3) is plain


def test_a_weighted_model_s_points_count_against_the_match_by_their_confidence() -> None:
    walls = _square_walls()
    # the model: the walls seen on every one of four visits (weight 4), and 12 points seen
    # once (weight 1) along a line through the room; the data sees the walls only
    once = np.column_stack([np.linspace(-2.0, 2.0, 12), np.full(12, 1.0)])
    points = np.vstack([walls, once])
    weights = np.concatenate([np.full(len(walls), 4.0), np.ones(len(once))])
    weighted = RoomModel(points, weights, viewpoints_xy=np.zeros((1, 2)))
    unit = RoomModel.from_points(points, viewpoint_xy=(0.0, 0.0))
    plain = _match_at_identity(len(walls))
    by_weight = viewpoint_scored(weighted, plain, walls, radius_m=0.3)
    by_count = viewpoint_scored(unit, plain, walls, radius_m=0.3)
    # every data point matched (40 of 40); the model's side: 40 of 52 points, or by weight
    # 160 of 172, times its 52 comparable points
    assert by_count.matched_fraction == (40 + 40) / (40 + 52)
    assert by_weight.matched_fraction == (40 + 160 * 52 / 172) / (40 + 52)
    assert by_weight.comparable_points == by_count.comparable_points == 40 + 52
    # the memo's share of the same fit is kept beside it
    assert by_weight.memo_fraction == plain.matched_fraction
