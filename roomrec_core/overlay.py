"""A scan laid over a room model at a pose: which of its cells the model explains.

Recognition works on the scan's occupied cells (one point per 1-foot cell, :mod:`grid`) and
counts a data point as matched when a model point lies within the match radius of it at the
fitted pose (:func:`roomrec_core.fit.fit_quality`). :func:`overlay` answers the same question
point by point, so that a picture can show the matched and the unmatched ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from roomrec_core.geometry import FloatArray, Pose2, as_points
from roomrec_core.grid import CELL_SIZE_M, occupied_cells


@dataclass(frozen=True, eq=False)
class Overlay:
    """A scan's cells in a room's frame and whether each is matched.

    Attributes
    ----------
    cells_room_xy : ndarray, shape (N, 2)
        The scan's occupied cells mapped into the room frame, metres.
    matched : ndarray of bool, shape (N,)
        A model point lies within the match radius of the cell.
    radius_m : float
        The match radius used, metres.
    """

    cells_room_xy: FloatArray
    matched: NDArray[np.bool_]
    radius_m: float

    @property
    def matched_fraction(self) -> float:
        """Share of the scan's cells that are matched (0 for an empty scan)."""
        return float(self.matched.mean()) if len(self.matched) else 0.0


def overlay(
    model_points_xy: ArrayLike,
    scan_points_xy: ArrayLike,
    room_from_scan: Pose2,
    *,
    radius_m: float,
    cell_size_m: float = CELL_SIZE_M,
) -> Overlay:
    """Lay the scan over the model at ``room_from_scan``.

    Parameters
    ----------
    model_points_xy : array_like, shape (M, 2)
        The model's points, room frame, metres.
    scan_points_xy : array_like, shape (N, 2)
        The scan's groundplane points, scan frame, metres (reduced to occupied cells here).
    room_from_scan : Pose2
        The scan frame in the room frame (a recognition's pose).
    radius_m : float
        Match radius, metres (the recognition's, ``RecognitionConfig.radius_m``).
    cell_size_m : float
        Grid spacing of the reduction (the model's).

    Returns
    -------
    Overlay
    """
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"radius_m must be a positive distance in metres, got {radius_m}")
    model = as_points(model_points_xy, name="model_points_xy")
    cells = occupied_cells(
        as_points(scan_points_xy, name="scan_points_xy"), cell_size_m=cell_size_m
    )
    in_room = room_from_scan.apply(cells) if len(cells) else cells
    if len(model) == 0 or len(in_room) == 0:
        return Overlay(in_room, np.zeros(len(in_room), dtype=bool), float(radius_m))
    distance_m, _ = cKDTree(model).query(in_room, k=1, distance_upper_bound=radius_m)
    return Overlay(in_room, np.asarray(distance_m <= radius_m), float(radius_m))
