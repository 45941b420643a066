"""The memo's 1-foot occupancy grid: one point per occupied cell."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.grid import CELL_SIZE_M, cell_indices, occupied_cells

coords = st.floats(-20, 20, allow_nan=False)
point_sets = st.lists(st.tuples(coords, coords), min_size=1, max_size=60).map(np.array)


def test_cell_size_is_one_foot() -> None:
    assert CELL_SIZE_M == pytest.approx(0.3048)


def test_points_in_one_cell_become_their_mean() -> None:
    pts = [[0.10, 0.10], [0.20, 0.20], [0.05, 0.25], [0.40, 0.10]]
    out = occupied_cells(pts)
    assert_allclose(out, [[0.35 / 3, 0.55 / 3], [0.40, 0.10]])


def test_negative_coordinates_floor_to_the_cell_below() -> None:
    assert cell_indices([[-0.01, 0.31]]).tolist() == [[-1, 1]]
    assert_allclose(
        occupied_cells([[-0.01, 0.31]], use_cell_centres=True),
        [[-0.5 * CELL_SIZE_M, 1.5 * CELL_SIZE_M]],
    )


def test_empty_input_gives_empty_output() -> None:
    assert occupied_cells(np.empty((0, 2))).shape == (0, 2)


def test_rejects_non_positive_cell_size() -> None:
    with pytest.raises(ValueError, match="cell_size_m must be positive"):
        occupied_cells([[0.0, 0.0]], cell_size_m=0.0)


@given(point_sets, st.integers(0, 2**16))
def test_result_does_not_depend_on_point_order(pts: np.ndarray, seed: int) -> None:
    shuffled = pts[np.random.default_rng(seed).permutation(len(pts))]
    assert_allclose(occupied_cells(shuffled), occupied_cells(pts), atol=1e-9)


@given(point_sets)
def test_one_point_per_occupied_cell_inside_that_cell(pts: np.ndarray) -> None:
    out = occupied_cells(pts)
    cells = np.unique(cell_indices(pts), axis=0)  # sorted, as the output is
    assert len(out) == len(cells)
    # Each cell's mean lies inside that cell (the cell is convex).
    assert np.all(np.abs(out / CELL_SIZE_M - (cells + 0.5)) <= 0.5 + 1e-9)
    assert_allclose(occupied_cells(pts, use_cell_centres=True), (cells + 0.5) * CELL_SIZE_M)
