"""Station views from a stream of planar laser scans and poses: one cut for every reader.

A robot's laser stream (a Carmen log, a ROS bag, a live topic) becomes what the daemon takes:
one *station view* every ``spacing_m`` of travel, the scans of the travel window around the
station pasted together in the station's own frame, limited in range and reduced to occupied
cells, with the robot's motion since the previous station (the API's ``odometry``).

The poses may be corrected (SLAM) or raw odometry: the views are as sharp as the poses are
locally consistent over ``window_m`` of travel, and the odometry between stations is the one
the poses tell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from roomrec_core.geometry import FloatArray, Pose2, wrap_angle
from roomrec_core.grid import CELL_SIZE_M, occupied_cells


@dataclass(frozen=True, eq=False)
class LaserScan2D:
    """One planar laser scan: ranges with their beam geometry, or points, and a time.

    Either ``ranges_m`` (with ``angle_min_rad`` and ``angle_increment_rad``, as in
    ``sensor_msgs/msg/LaserScan``) or ``points_xy`` is given.

    Attributes
    ----------
    t_s : float
        Time of the scan, seconds (any epoch, the same as the poses').
    ranges_m : ndarray, shape (n,), optional
        Beam ranges in metres; beam ``i`` points at ``angle_min_rad + i * angle_increment_rad``
        (counter-clockwise, REP-103 laser frame).
    angle_min_rad, angle_increment_rad : float
        Bearing of beam 0 and the step between beams, radians.
    range_min_m, range_max_m : float
        Valid ranges are in ``[range_min_m, range_max_m)``; NaN, infinite and out-of-range
        readings (no return, too close) are dropped.
    points_xy : ndarray, shape (K, 2), optional
        Beam end points in the laser frame, metres (already filtered).
    """

    t_s: float
    ranges_m: FloatArray | None = None
    angle_min_rad: float = -math.pi / 2
    angle_increment_rad: float = math.pi / 180
    range_min_m: float = 0.0
    range_max_m: float = math.inf
    points_xy: FloatArray | None = None

    def __post_init__(self) -> None:
        if (self.ranges_m is None) == (self.points_xy is None):
            raise ValueError("a LaserScan2D takes exactly one of ranges_m or points_xy")

    def points(self) -> FloatArray:
        """Beam end points of shape (K, 2) in the laser frame, invalid readings dropped."""
        if self.points_xy is not None:
            return np.asarray(self.points_xy, dtype=np.float64).reshape(-1, 2)
        r = np.asarray(self.ranges_m, dtype=np.float64)
        a = self.angle_min_rad + np.arange(len(r)) * self.angle_increment_rad
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(r) & (r >= self.range_min_m) & (r < self.range_max_m)
        r, a = r[keep], a[keep]
        return np.column_stack((r * np.cos(a), r * np.sin(a)))


@dataclass(frozen=True, eq=False)
class StationView:
    """Laser points around one station of the trajectory, in the station's own frame.

    Attributes
    ----------
    points_xy : ndarray, shape (N, 2)
        Groundplane points (metres) in the station frame (REP-103: x forward, y left).
    world_from_scan : Pose2
        Pose of the station frame in the world (or odometry) frame of the input poses.
    t_s : float
        Timestamp of the station's scan, seconds.
    index : int
        Position of the station along the stream (0, 1, 2, ...).
    odometry : Pose2 or None
        The motion since the previous station: this station's frame in the previous
        station's frame (the API's ``odometry``); None for the first station.
    """

    points_xy: FloatArray
    world_from_scan: Pose2
    t_s: float
    index: int
    odometry: Pose2 | None = None


def travelled_m(poses: Sequence[Pose2]) -> FloatArray:
    """Arc length of the trajectory at each pose, metres, shape (n,), starting at 0."""
    xy = np.array([[p.x, p.y] for p in poses], dtype=np.float64).reshape(-1, 2)
    step = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    return np.concatenate(([0.0], np.cumsum(step)))


def station_views(
    scans: Sequence[LaserScan2D],
    poses: Sequence[Pose2],
    *,
    spacing_m: float = 2.0,
    window_m: float = 3.0,
    view_range_m: float = 16.0,
    cell_size_m: float = CELL_SIZE_M,
    base_from_laser: Pose2 | None = None,
) -> list[StationView]:
    """Cut a laser stream into station views, each in its station's frame.

    Stations are placed every ``spacing_m`` of travel along the trajectory (at the first scan
    at or past that arc length). A view pastes together the scans taken within ``window_m`` of
    travel before or after the station (a turn on the spot costs no travel, so all of its scans
    count), expressed in the station frame and limited to ``view_range_m`` around the station,
    then reduced to occupied cells of ``cell_size_m``.

    Parameters
    ----------
    scans : sequence of LaserScan2D
        The scans in time order.
    poses : sequence of Pose2
        ``world_from_base`` at each scan's time (corrected or odometry), same length.
    spacing_m : float
        Travel between stations, metres.
    window_m, view_range_m, cell_size_m : float
        Travel before and after a station whose scans its view gathers (0: its own scan);
        the range beyond which points are dropped; the occupied cells' size. Metres.
    base_from_laser : Pose2, optional
        Where the laser sits on the robot (the ``base_link`` to laser transform); the poses
        are then the robot's, and the views in its frame. None: the poses are the laser's.

    Returns
    -------
    list of StationView
        One view per station, in trajectory order, with the odometry between stations.
        ``ValueError`` if a length is not positive or ``scans`` and ``poses`` differ in length.
    """
    _check_cut(len(scans), len(poses), spacing_m, window_m, view_range_m)
    if not scans:
        return []
    arc_m = travelled_m(poses)
    local = [s.points() for s in scans]
    if base_from_laser is not None:
        local = [base_from_laser.apply(pts) for pts in local]
    targets = np.arange(0.0, arc_m[-1] + 1e-9, spacing_m)
    station_ids = np.unique(np.searchsorted(arc_m, targets).clip(0, len(scans) - 1))
    views: list[StationView] = []
    for k, i in enumerate(station_ids):
        station = poses[int(i)]
        near = [int(j) for j in np.flatnonzero(np.abs(arc_m - arc_m[i]) <= window_m)]
        cells = _view_cells(
            station, [(poses[j], local[j]) for j in near], view_range_m, cell_size_m
        )
        odometry = views[-1].world_from_scan.inverse() @ station if views else None
        views.append(StationView(cells, station, scans[int(i)].t_s, k, odometry))
    return views


def _check_cut(
    n_scans: int, n_poses: int, spacing_m: float, window_m: float, view_range_m: float
) -> None:
    if spacing_m <= 0 or window_m < 0 or view_range_m <= 0:
        raise ValueError("spacing_m and view_range_m must be positive and window_m >= 0")
    if n_scans != n_poses:
        raise ValueError(f"one pose per scan: got {n_scans} scans and {n_poses} poses")


def _view_cells(
    station: Pose2,
    scans: list[tuple[Pose2, FloatArray]],
    view_range_m: float,
    cell_size_m: float,
) -> FloatArray:
    """The occupied cells of ``scans`` (``world_from_scan`` and the points in the scan frame)
    in the station frame, within ``view_range_m`` of it."""
    station_from_world = station.inverse()
    chunks = [
        station_from_world.apply(world_from_scan.apply(pts)) for world_from_scan, pts in scans
    ]
    pts = np.concatenate(chunks) if chunks else np.empty((0, 2))
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= view_range_m]
    cells = occupied_cells(pts, cell_size_m=cell_size_m)
    cells.setflags(write=False)
    return cells


def interpolate_poses(t_s: ArrayLike, pose_t_s: ArrayLike, poses: Sequence[Pose2]) -> list[Pose2]:
    """The poses at times ``t_s``, linearly interpolated between timestamped ``poses``.

    Positions are interpolated linearly, headings along the shorter arc; times before the
    first or after the last pose take the nearest pose.

    Parameters
    ----------
    t_s : array_like, shape (m,)
        Query times, seconds.
    pose_t_s : array_like, shape (n,)
        Times of ``poses``, seconds, non-decreasing.
    poses : sequence of Pose2
        ``world_from_base`` at ``pose_t_s``, n >= 1.

    Raises
    ------
    ValueError
        If there are no poses, the lengths differ or the times decrease.
    """
    tq = np.asarray(t_s, dtype=np.float64).reshape(-1)
    tp = np.asarray(pose_t_s, dtype=np.float64).reshape(-1)
    if len(tp) == 0 or len(tp) != len(poses):
        raise ValueError(f"need one time per pose and at least one: {len(tp)} vs {len(poses)}")
    if np.any(np.diff(tp) < 0):
        raise ValueError("pose_t_s must be non-decreasing; sort the poses by time")
    xyt = np.array([[p.x, p.y, p.theta] for p in poses], dtype=np.float64)
    heading = np.unwrap(xyt[:, 2])
    x = np.interp(tq, tp, xyt[:, 0])
    y = np.interp(tq, tp, xyt[:, 1])
    th = np.interp(tq, tp, heading)
    return [
        Pose2(float(a), float(b), wrap_angle(float(c))) for a, b, c in zip(x, y, th, strict=True)
    ]
