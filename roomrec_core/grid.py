"""The memo's occupancy grid: a 1-foot grid on the floor, one feature per occupied cell.

Each occupied cell is represented by the mean of the groundplane points that fall
in it (not the cell centre), so the grid abstraction keeps sub-cell accuracy for
pose estimation while keeping the memo's one-point-per-cell data reduction.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from roomrec_core.geometry import FloatArray, as_points

CELL_SIZE_M = 0.3048  # one foot, as in the memo


def cell_indices(points_xy: ArrayLike, *, cell_size_m: float = CELL_SIZE_M) -> np.ndarray:
    """Integer cell indices of shape (N, 2) for points of shape (N, 2)."""
    pts = as_points(points_xy)
    return np.floor(pts / cell_size_m).astype(np.int64)


def occupied_cells(
    points_xy: ArrayLike, *, cell_size_m: float = CELL_SIZE_M, use_cell_centres: bool = False
) -> FloatArray:
    """Reduce groundplane points to one point per occupied grid cell.

    Parameters
    ----------
    points_xy : array_like, shape (N, 2)
        Groundplane feature points in metres, in the scan frame.
    cell_size_m : float
        Grid spacing; the memo's 1 foot by default.
    use_cell_centres : bool
        Return the cell centres instead of the per-cell mean of the points.

    Returns
    -------
    ndarray, shape (M, 2)
        One point per occupied cell, in a deterministic (sorted by cell) order.
    """
    if cell_size_m <= 0:
        raise ValueError(f"cell_size_m must be positive, got {cell_size_m}")
    pts = as_points(points_xy)
    if len(pts) == 0:
        return pts
    idx = np.floor(pts / cell_size_m).astype(np.int64)
    # one integer key per cell, ordered as the (ix, iy) pairs are (np.unique on rows is slow)
    lo = idx.min(axis=0)
    span_y = int(idx[:, 1].max() - lo[1]) + 1
    key = (idx[:, 0] - lo[0]) * span_y + (idx[:, 1] - lo[1])
    cells, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    if use_cell_centres:
        ix, iy = np.divmod(cells, span_y)
        return (np.column_stack((ix + lo[0], iy + lo[1])).astype(np.float64) + 0.5) * cell_size_m
    sx = np.bincount(inverse, weights=pts[:, 0], minlength=len(cells))
    sy = np.bincount(inverse, weights=pts[:, 1], minlength=len(cells))
    return np.column_stack((sx, sy)) / counts[:, None]
