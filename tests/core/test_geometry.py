"""Pose2: SE(2) composition, inverse and application with known answers and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.geometry import Pose2, as_points, wrap_angle

coords = st.floats(-50, 50, allow_nan=False)
angles = st.floats(-10, 10, allow_nan=False)
poses = st.builds(Pose2, coords, coords, angles)
point_sets = st.lists(st.tuples(coords, coords), min_size=1, max_size=20).map(np.array)


def test_apply_rotates_then_translates() -> None:
    pose = Pose2(1.0, 2.0, math.pi / 2)
    assert_allclose(pose.apply([[1.0, 0.0], [0.0, 1.0]]), [[1.0, 3.0], [0.0, 2.0]], atol=1e-12)


def test_compose_applies_the_right_pose_first() -> None:
    a_from_b = Pose2(1.0, 0.0, math.pi / 2)
    b_from_c = Pose2(1.0, 0.0, 0.0)
    a_from_c = a_from_b @ b_from_c
    assert_allclose([a_from_c.x, a_from_c.y, a_from_c.theta], [1.0, 1.0, math.pi / 2], atol=1e-12)


def test_inverse_known_answer() -> None:
    inv = Pose2(2.0, 0.0, math.pi / 2).inverse()
    assert_allclose([inv.x, inv.y, inv.theta], [0.0, 2.0, -math.pi / 2], atol=1e-12)


def test_matrix_round_trip() -> None:
    pose = Pose2(-0.3, 4.0, 2.5)
    back = Pose2.from_matrix(pose.as_matrix())
    assert_allclose([back.x, back.y, back.theta], [pose.x, pose.y, pose.theta], atol=1e-12)
    assert_allclose(Pose2.from_matrix(pose.as_matrix()[:2]).as_matrix(), pose.as_matrix())


def test_distance_to_wraps_the_angle() -> None:
    d_m, d_rad = Pose2(0.0, 0.0, math.pi - 0.1).distance_to(Pose2(3.0, 4.0, -math.pi + 0.1))
    assert d_m == pytest.approx(5.0)
    assert d_rad == pytest.approx(0.2)


@given(poses, poses, point_sets)
def test_compose_equals_applying_in_turn(a: Pose2, b: Pose2, pts: np.ndarray) -> None:
    assert_allclose((a @ b).apply(pts), a.apply(b.apply(pts)), atol=1e-8)


@given(poses, point_sets)
def test_inverse_undoes_apply(pose: Pose2, pts: np.ndarray) -> None:
    assert_allclose(pose.inverse().apply(pose.apply(pts)), pts, atol=1e-8)
    ident = pose @ pose.inverse()
    assert_allclose([ident.x, ident.y], [0.0, 0.0], atol=1e-9)
    assert abs(wrap_angle(ident.theta)) < 1e-9


@given(poses, point_sets)
def test_apply_preserves_distances(pose: Pose2, pts: np.ndarray) -> None:
    out = pose.apply(pts)
    assert_allclose(
        np.linalg.norm(out - out[0], axis=1), np.linalg.norm(pts - pts[0], axis=1), atol=1e-8
    )


@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_wrap_angle_lands_in_half_open_range_and_keeps_the_direction(theta: float) -> None:
    w = wrap_angle(theta)
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(theta), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(theta), abs=1e-9)


def test_as_points_validates_shape_and_values() -> None:
    assert as_points([]).shape == (0, 2)
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        as_points([[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match="NaN or infinite"):
        as_points([[1.0, float("nan")]])
