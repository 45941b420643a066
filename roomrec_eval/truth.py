"""The truth of the evaluations: when a pose is wrong, and how much of a view a model covers.

Every evaluation, benchmark and test that compares an answer with the truth (the corrected
poses of a real log, or the simulator's poses) uses these definitions.

A pose is *wrong* when it is off the true one by more than ``MAX_ERROR_M`` (0.5 m) in
translation or ``MAX_ERROR_RAD`` (5 degrees) in rotation: a recognition's ``room_from_scan``
against ``world_from_room^-1 @ world_from_scan``, or a merge's ``survivor_from_absorbed``
against ``world_from_survivor^-1 @ world_from_absorbed``.

The *coverage* of a query view by a model view is the share of the query's cells within one
cell of a model cell when the query is put where it truly is in the model's frame. A query
*has a true match* when some model covers ``TRUE_MATCH_COVERAGE`` (70 %) of it; a model
*covers the place* of a query when it covers ``COVERS_PLACE`` (half) of it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from roomrec_core.datasets.carmen import StationView
from roomrec_core.geometry import Pose2

MAX_ERROR_M = 0.5
MAX_ERROR_RAD = math.radians(5.0)
TRUE_MATCH_COVERAGE = 0.7
COVERS_PLACE = 0.5


def pose_error(pose: Pose2, truth: Pose2) -> tuple[float, float]:
    """Translation (m) and absolute rotation (rad) between ``pose`` and the true pose."""
    return pose.distance_to(truth)


def error_is_wrong(
    error_m: float,
    error_rad: float,
    *,
    max_error_m: float = MAX_ERROR_M,
    max_error_rad: float = MAX_ERROR_RAD,
) -> bool:
    """Whether a pose error (see :func:`pose_error`) makes the pose wrong.

    Parameters
    ----------
    error_m, error_rad : float
        Translation (m) and rotation (rad) off the truth.
    max_error_m, max_error_rad : float
        The limits; the project's 0.5 m and 5 degrees unless an experiment sets its own.

    Returns
    -------
    bool
        True when either error exceeds its limit.
    """
    return error_m > max_error_m or error_rad > max_error_rad


def is_wrong(pose: Pose2, truth: Pose2) -> bool:
    """Whether ``pose`` is more than 0.5 m or 5 degrees off the true pose ``truth``."""
    return error_is_wrong(*pose_error(pose, truth))


def coverage(model_view: StationView, query_view: StationView, *, radius_m: float = 0.3) -> float:
    """Share of the query's cells within ``radius_m`` of a model cell under the true poses.

    Parameters
    ----------
    model_view, query_view : StationView
        Station views of one log; their ``world_from_scan`` are the corrected poses.
    radius_m : float
        How close a query cell must come to a model cell (one 1-foot cell by default).

    Returns
    -------
    float
        In [0, 1]; 0 when either view is empty.
    """
    if len(model_view.points_xy) == 0 or len(query_view.points_xy) == 0:
        return 0.0
    model_from_query = model_view.world_from_scan.inverse() @ query_view.world_from_scan
    d, _ = cKDTree(model_view.points_xy).query(
        model_from_query.apply(query_view.points_xy), distance_upper_bound=radius_m
    )
    return float(np.mean(np.isfinite(d)))
