"""Weighted room models: the memo's grid abstraction, built up and maintained over time."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from roomrec_core.geometry import FloatArray, as_points
from roomrec_core.grid import CELL_SIZE_M, occupied_cells


@dataclass(frozen=True, eq=False)
class RoomModel:
    """A room model in its own (room) frame.

    Attributes
    ----------
    points_xy : ndarray, shape (N, 2)
        Feature locations in the room frame, metres (refined weighted means).
    weights : ndarray, shape (N,)
        Confidence of each point; 1 when first seen.
    last_seen_s : ndarray, shape (N,)
        Clock time (seconds since the epoch) each point was last seen.
    sightings : ndarray, shape (N,)
        How many data points have been merged into each point (for refinement).
    uses : int
        How many times the model has been used (recognized against) so far.
    cell_size_m : float
        Grid spacing of the representation.
    """

    points_xy: FloatArray
    weights: FloatArray
    last_seen_s: FloatArray = field(default_factory=lambda: np.empty(0))
    sightings: FloatArray = field(default_factory=lambda: np.empty(0))
    uses: int = 0
    cell_size_m: float = CELL_SIZE_M

    def __post_init__(self) -> None:
        n = len(self.points_xy)
        pts = as_points(self.points_xy)
        w = np.asarray(self.weights, dtype=np.float64).reshape(-1)
        seen = np.asarray(self.last_seen_s, dtype=np.float64).reshape(-1)
        sight = np.asarray(self.sightings, dtype=np.float64).reshape(-1)
        if len(seen) == 0:
            seen = np.zeros(n)
        if len(sight) == 0:
            sight = np.ones(n)
        if not (len(w) == len(seen) == len(sight) == n):
            raise ValueError(
                "points_xy, weights, last_seen_s and sightings must have the same length, got "
                f"{n}, {len(w)}, {len(seen)}, {len(sight)}"
            )
        for name, arr in (
            ("points_xy", pts),
            ("weights", w),
            ("last_seen_s", seen),
            ("sightings", sight),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @staticmethod
    def from_points(
        points_xy: ArrayLike,
        *,
        seen_at_s: float = 0.0,
        cell_size_m: float = CELL_SIZE_M,
    ) -> RoomModel:
        """A new model from one scan's groundplane points: one point per occupied cell, weight 1."""
        cells = occupied_cells(points_xy, cell_size_m=cell_size_m)
        n = len(cells)
        return RoomModel(
            points_xy=cells,
            weights=np.ones(n),
            last_seen_s=np.full(n, float(seen_at_s)),
            sightings=np.ones(n),
            cell_size_m=cell_size_m,
        )

    def __len__(self) -> int:
        return len(self.points_xy)
