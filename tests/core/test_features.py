"""The memo's segment filter (>= 0.61 m, slope >= 4, no floor or ceiling) and projection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.features import SegmentFilter, keep_mask, project_segments


def vertical(x: float, y: float, z0: float, z1: float, lean_m: float = 0.0) -> list[float]:
    return [x, y, z0, x + lean_m, y, z1]


def test_defaults_are_the_memo_values() -> None:
    limits = SegmentFilter()
    assert limits.min_length_m == pytest.approx(0.61)
    assert limits.min_slope == pytest.approx(4.0)


def test_short_segments_are_dropped_long_ones_kept() -> None:
    segs = [vertical(1, 1, 0.5, 1.10), vertical(1, 1, 0.5, 1.12), vertical(1, 1, 0.0, 2.0)]
    assert keep_mask(segs).tolist() == [False, True, True]


def test_slope_below_four_is_dropped() -> None:
    # dz = 1 m over a horizontal run of 0.25 m is slope 4 exactly; 0.26 m is less.
    segs = [vertical(0, 0, 0.5, 1.5, lean_m=0.25), vertical(0, 0, 0.5, 1.5, lean_m=0.26)]
    assert keep_mask(segs).tolist() == [True, False]


def test_horizontal_segments_are_dropped() -> None:
    assert not keep_mask([[0.0, 0.0, 1.0, 2.0, 0.0, 1.0]])[0]


def test_floor_and_ceiling_features_are_dropped() -> None:
    loose = SegmentFilter(min_length_m=0.01)
    segs = [
        vertical(0, 0, 0.00, 0.04),  # wholly on the floor
        vertical(0, 0, 0.00, 0.06),  # reaches above the floor band
        vertical(0, 0, 2.60, 2.70),  # wholly on the ceiling
        vertical(0, 0, 2.45, 2.70),  # reaches below the ceiling band
    ]
    assert keep_mask(segs, loose).tolist() == [False, True, False, True]
    # With the memo's length limit too: a tall edge above 2.5 m is still a ceiling feature.
    assert keep_mask([vertical(0, 0, 2.55, 3.3), vertical(0, 0, 2.4, 3.3)]).tolist() == [
        False,
        True,
    ]


def test_projection_is_the_midpoint_on_the_floor_in_input_order() -> None:
    segs = [
        vertical(1.0, 2.0, 0.0, 2.0, lean_m=0.2),
        vertical(9.0, 9.0, 0.0, 0.3),  # dropped
        [-3.0, 0.5, 0.2, -3.0, 0.7, 1.4],
    ]
    assert_allclose(project_segments(segs), [[1.1, 2.0], [-3.0, 0.6]])


def test_empty_and_bad_input() -> None:
    assert project_segments(np.empty((0, 6))).shape == (0, 2)
    with pytest.raises(ValueError, match=r"shape \(N, 6\)"):
        project_segments([[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="NaN or infinite"):
        project_segments([[0.0, 0.0, 0.0, 0.0, 0.0, float("inf")]])


@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(0.1, 1.5), st.floats(0.61, 1.0))
def test_a_plumb_edge_in_the_room_projects_to_its_foot(
    x: float, y: float, z0: float, length: float
) -> None:
    out = project_segments([vertical(x, y, z0, z0 + length + 0.001)])
    assert_allclose(out, [[x, y]], atol=1e-12)


@given(st.lists(st.floats(0.0, 3.0), min_size=6, max_size=6))
def test_mask_agrees_with_the_definitions(seg: list[float]) -> None:
    s = np.array(seg)
    d = s[3:] - s[:3]
    horizontal = float(np.hypot(d[0], d[1]))
    expected = (
        float(np.linalg.norm(d)) >= 0.61
        and abs(d[2]) >= 4.0 * horizontal
        and max(s[2], s[5]) > 0.05
        and min(s[2], s[5]) < 2.5
    )
    assert bool(keep_mask([seg])[0]) == expected
