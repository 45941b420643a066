"""What a model could have seen: the region its founding scans observed, from where they stood.

A model built from scans taken at a few spots (its *viewpoints*, in the room frame) holds
only what those spots saw: features out of their range, or hidden behind furniture, are
absent from the model not because the room lacks them but because the model never looked.
A data point there cannot contradict the model; it is *not comparable*.

The observed region of one viewpoint is approximated from the model's own points (the
model keeps no free space): seen from the viewpoint, the model's points sorted by bearing
trace the nearest surfaces it saw, and the region is the star-shaped polygon whose range at
each bearing is interpolated linearly (in bearing) between the neighbouring points. A
cabinet's front corners pull that range in, so what lies behind the cabinet is outside; a
wall's features are on the outline, the room beyond them is outside. Linear interpolation
in bearing runs outside the straight wall between two features (it is generous): a data
point the model might have seen counts as comparable. A data point is comparable when it
lies within ``margin_m`` of the observed region of *any* viewpoint, or has a model point
within the match radius (a matched point always counts).
"""

from __future__ import annotations

import numpy as np

from roomrec_core.geometry import FloatArray

MIN_RANGE_M = 1e-6


def observed_range_m(
    model_points_xy: FloatArray, viewpoint_xy: FloatArray, bearings_rad: FloatArray
) -> FloatArray:
    """Range of one viewpoint's observed region at each bearing, metres.

    Parameters
    ----------
    model_points_xy : ndarray, shape (N, 2)
        Model points, room frame, metres.
    viewpoint_xy : ndarray, shape (2,)
        Where a founding scan was taken, room frame, metres.
    bearings_rad : ndarray, shape (M,)
        Bearings from the viewpoint (room frame), radians.

    Returns
    -------
    ndarray, shape (M,)
        The model points' range interpolated linearly in bearing (periodic); zeros when the
        model has no point away from the viewpoint.
    """
    rel = np.asarray(model_points_xy, dtype=np.float64) - np.asarray(viewpoint_xy).reshape(1, 2)
    rng = np.hypot(rel[:, 0], rel[:, 1])
    keep = rng > MIN_RANGE_M
    if not np.any(keep):
        return np.zeros(len(bearings_rad))
    bearing = np.arctan2(rel[keep, 1], rel[keep, 0])
    out: FloatArray = np.interp(bearings_rad, bearing, rng[keep], period=2.0 * np.pi)
    return out


def comparable_mask(
    model_points_xy: FloatArray,
    viewpoints_xy: FloatArray,
    data_room_xy: FloatArray,
    *,
    margin_m: float,
) -> np.ndarray:
    """Which data points lie in the region the model's viewpoints observed.

    Parameters
    ----------
    model_points_xy : ndarray, shape (N, 2)
        Model points, room frame, metres.
    viewpoints_xy : ndarray, shape (K, 2)
        Where the model's scans were taken, room frame, metres; ``K >= 1``.
    data_room_xy : ndarray, shape (M, 2)
        Data points mapped into the room frame (at the fit's pose), metres.
    margin_m : float
        How far outside the observed outline a data point still counts (the match radius:
        a point on the outline is a point the model saw), metres.

    Returns
    -------
    ndarray of bool, shape (M,)
        True where some viewpoint's observed range at the point's bearing reaches the
        point's range less ``margin_m``.
    """
    views = np.asarray(viewpoints_xy, dtype=np.float64).reshape(-1, 2)
    if len(views) == 0:
        raise ValueError("viewpoints_xy is empty: a model without viewpoints has no region")
    data = np.asarray(data_room_xy, dtype=np.float64).reshape(-1, 2)
    inside = np.zeros(len(data), dtype=bool)
    for v in views:
        rel = data - v
        reach = observed_range_m(model_points_xy, v, np.arctan2(rel[:, 1], rel[:, 0]))
        inside |= np.hypot(rel[:, 0], rel[:, 1]) <= reach + margin_m
    return inside
