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
END_ON_RAD = np.radians(30.0)


def _outline(
    model_points_xy: FloatArray, viewpoint_xy: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """The model's points seen from the viewpoint, by bearing: (bearing, range, xy relative to
    the viewpoint), or ``None`` when no point is away from the viewpoint."""
    rel = np.asarray(model_points_xy, dtype=np.float64) - np.asarray(viewpoint_xy).reshape(1, 2)
    rng = np.hypot(rel[:, 0], rel[:, 1])
    keep = rng > MIN_RANGE_M
    if not np.any(keep):
        return None
    bearing = np.arctan2(rel[keep, 1], rel[keep, 0])
    order = np.argsort(bearing, kind="stable")
    return bearing[order], rng[keep][order], rel[keep][order]


def observed_range_m(
    model_points_xy: FloatArray, viewpoint_xy: FloatArray, bearings_rad: FloatArray
) -> FloatArray:
    """Range of one viewpoint's observed outline at each bearing, metres.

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
    outline = _outline(model_points_xy, viewpoint_xy)
    if outline is None:
        return np.zeros(len(bearings_rad))
    bearing, rng, _ = outline
    out: FloatArray = np.interp(bearings_rad, bearing, rng, period=2.0 * np.pi)
    return out


def _end_on(
    outline: tuple[FloatArray, FloatArray, FloatArray], bearings_rad: FloatArray
) -> np.ndarray:
    """Whether the outline's edge at each bearing is seen within ``END_ON_RAD`` of end-on
    from the viewpoint: the jump from a nearer thing to a farther one behind it, not a
    surface (a wall seen that obliquely shows the stereo front end no vertical edges)."""
    bearing, _, rel = outline
    n = len(bearing)
    j = np.searchsorted(bearing, bearings_rad, side="right") % n  # the next point by bearing
    i = (j - 1) % n
    edge = rel[j] - rel[i]
    length = np.hypot(edge[:, 0], edge[:, 1])
    mid = 0.5 * (rel[i] + rel[j])
    mid_len = np.hypot(mid[:, 0], mid[:, 1])
    cross = np.abs(edge[:, 0] * mid[:, 1] - edge[:, 1] * mid[:, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        sin_angle = cross / (length * mid_len)
    return np.asarray((length > MIN_RANGE_M) & (sin_angle < np.sin(END_ON_RAD)))


def comparable_mask(
    model_points_xy: FloatArray,
    viewpoints_xy: FloatArray,
    data_room_xy: FloatArray,
    *,
    margin_m: float,
) -> np.ndarray:
    """Which data points lie where the model's viewpoints could have seen them.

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
        False where, from every viewpoint, the point is out of range (farther than any model
        point, by ``margin_m``) or hidden (outside the outline, behind an edge seen end-on);
        True elsewhere: inside some viewpoint's outline, or beyond a surface it saw there
        (a contradiction, as in the memo's share).
    """
    views = np.asarray(viewpoints_xy, dtype=np.float64).reshape(-1, 2)
    if len(views) == 0:
        raise ValueError("viewpoints_xy is empty: a model without viewpoints has no region")
    data = np.asarray(data_room_xy, dtype=np.float64).reshape(-1, 2)
    seen = np.zeros(len(data), dtype=bool)
    for v in views:
        outline = _outline(model_points_xy, v)
        if outline is None:
            continue
        rel = data - v
        phi = np.arctan2(rel[:, 1], rel[:, 0])
        rho = np.hypot(rel[:, 0], rel[:, 1])
        reach = np.interp(phi, outline[0], outline[1], period=2.0 * np.pi)
        inside = rho <= reach + margin_m
        in_range = rho <= outline[1].max() + margin_m
        seen |= inside | (in_range & ~_end_on(outline, phi))
    return seen
