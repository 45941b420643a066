"""A scan over a model at a pose: matched and unmatched cells, as recognition counts them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core import Pose2, RoomModel, match, sim
from roomrec_core.fit import fit_quality, model_lookup
from roomrec_core.grid import occupied_cells
from roomrec_core.overlay import overlay


def test_a_scan_taken_at_a_known_pose_is_matched_where_the_model_is() -> None:
    model_xy = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]])
    room_from_scan = Pose2(1.0, 0.5, math.radians(40))
    scan_xy = room_from_scan.inverse().apply(model_xy)
    # a point the model does not explain, 2 m from any model point
    scan_xy = np.vstack([scan_xy, room_from_scan.inverse().apply([[1.5, 4.0]])])
    out = overlay(model_xy, scan_xy, room_from_scan, radius_m=0.3)
    assert sorted(out.matched.tolist()) == [False, True, True, True, True]
    assert out.matched_fraction == pytest.approx(0.8)
    # the cells come back in the room frame: the unmatched one is where it was put
    assert_allclose(out.cells_room_xy[~out.matched], [[1.5, 4.0]], atol=1e-9)


def test_the_share_is_the_recognitions_own_for_the_pose_it_found() -> None:
    rng = np.random.default_rng(7)
    room = sim.make_room(rng, width_m=7.0, depth_m=5.0, n_furniture=2, name="r")
    first = sim.scan(room, sim.random_pose_in(room, rng), rng)
    model = RoomModel.from_points(occupied_cells(first))
    again = sim.scan(room, sim.random_pose_in(room, rng), rng)
    found = match(model, again)
    assert found is not None
    # the share search counts the share at its own pose when that matches more
    at = found.share_pose or found.pose
    out = overlay(model.points_xy, again, at, radius_m=0.3)
    quality = fit_quality(model_lookup(model), occupied_cells(again), at, radius_m=0.3)
    assert out.matched.sum() == quality.matched_data_points
    assert out.matched_fraction == pytest.approx(found.matched_fraction)


def test_an_empty_model_or_scan_matches_nothing_and_a_bad_radius_is_refused() -> None:
    assert overlay(np.empty((0, 2)), [[1.0, 1.0]], Pose2(), radius_m=0.3).matched.tolist() == [
        False
    ]
    empty = overlay([[0.0, 0.0]], np.empty((0, 2)), Pose2(), radius_m=0.3)
    assert empty.matched_fraction == 0.0 and empty.cells_room_xy.shape == (0, 2)
    with pytest.raises(ValueError, match="radius_m"):
        overlay([[0.0, 0.0]], [[0.0, 0.0]], Pose2(), radius_m=0.0)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-5, 5),
    st.floats(-5, 5),
    st.floats(-3.1, 3.1),
    st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), min_size=1, max_size=30),
    st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), min_size=1, max_size=30),
)
def test_moving_the_room_frame_with_the_pose_changes_nothing(
    x: float,
    y: float,
    theta: float,
    model: list[tuple[float, float]],
    scan: list[tuple[float, float]],
) -> None:
    """The model and the pose moved by one transform T: the same cells match, and they come
    back moved by T."""
    moved = Pose2(x, y, theta)
    pose = Pose2(0.4, -0.2, 0.3)
    here = overlay(np.array(model), np.array(scan), pose, radius_m=0.6)
    there = overlay(moved.apply(np.array(model)), np.array(scan), moved @ pose, radius_m=0.6)
    # away from the radius's edge, where rounding could tip a cell either way
    d_here = np.array([np.min(np.hypot(*(np.array(model) - c).T)) for c in here.cells_room_xy])
    clear = np.abs(d_here - 0.6) > 1e-6
    assert (here.matched == there.matched)[clear].all()
    assert_allclose(there.cells_room_xy, moved.apply(here.cells_room_xy), atol=1e-9)
