"""Station views from a laser stream: beams to points, the cut, odometry, interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from roomrec_core.geometry import Pose2
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.stations import LaserScan2D, interpolate_poses, station_views, travelled_m


def test_points_honour_angle_min_and_increment() -> None:
    scan = LaserScan2D(
        0.0,
        ranges_m=np.array([1.0, 2.0, 3.0]),
        angle_min_rad=-math.pi / 2,
        angle_increment_rad=math.pi / 2,
        range_max_m=10.0,
    )
    assert_allclose(scan.points(), [[0.0, -1.0], [2.0, 0.0], [0.0, 3.0]], atol=1e-12)


def test_points_drop_nan_inf_and_ranges_outside_min_max() -> None:
    ranges = np.array([np.nan, np.inf, -np.inf, 0.05, 0.1, 5.0, 30.0, 29.99])
    scan = LaserScan2D(
        0.0,
        ranges_m=ranges,
        angle_min_rad=0.0,
        angle_increment_rad=0.0,
        range_min_m=0.1,
        range_max_m=30.0,
    )
    assert_allclose(scan.points()[:, 0], [0.1, 5.0, 29.99])


def test_a_scan_takes_ranges_or_points_not_both() -> None:
    with pytest.raises(ValueError, match="exactly one"):
        LaserScan2D(0.0)
    with pytest.raises(ValueError, match="exactly one"):
        LaserScan2D(0.0, ranges_m=np.ones(3), points_xy=np.ones((3, 2)))


def _square_room_scan(pose: Pose2, t_s: float) -> LaserScan2D:
    """Points of a 10 m square room around the origin, seen from ``pose``, in its frame."""
    s = np.linspace(-5.0, 5.0, 201)
    walls = np.concatenate(
        [np.column_stack((s, np.full_like(s, v))) for v in (-5.0, 5.0)]
        + [np.column_stack((np.full_like(s, v), s)) for v in (-5.0, 5.0)]
    )
    return LaserScan2D(t_s, points_xy=pose.inverse().apply(walls))


def test_views_are_in_the_station_frame_every_spacing_with_the_odometry_between() -> None:
    poses = [Pose2(-4.0 + 0.5 * k, 0.2 * k, 0.05 * k) for k in range(17)]
    scans = [_square_room_scan(p, float(k)) for k, p in enumerate(poses)]
    views = station_views(scans, poses, spacing_m=2.0, window_m=1.0, view_range_m=20.0)
    arc = travelled_m(poses)
    assert len(views) == int(arc[-1] // 2.0) + 1
    assert [v.index for v in views] == list(range(len(views)))
    assert views[0].odometry is None
    for prev, view in zip(views, views[1:], strict=False):
        assert view.odometry is not None
        expected = prev.world_from_scan.inverse() @ view.world_from_scan
        assert_allclose(
            [view.odometry.x, view.odometry.y, view.odometry.theta],
            [expected.x, expected.y, expected.theta],
            atol=1e-12,
        )
    for view in views:  # every cell sits on a wall of the room, seen from the station
        world = view.world_from_scan.apply(view.points_xy)
        off_wall = np.min(np.abs(np.abs(world) - 5.0), axis=1)
        assert np.max(off_wall) <= CELL_SIZE_M


def test_base_from_laser_puts_the_view_in_the_robot_frame() -> None:
    laser = Pose2(0.3, 0.0, 0.0)
    poses = [Pose2(0.0, 0.0, 0.0)]
    robot_view = station_views([_square_room_scan(laser, 0.0)], poses, base_from_laser=laser)
    direct = station_views([_square_room_scan(Pose2(), 0.0)], poses)
    assert_allclose(robot_view[0].points_xy, direct[0].points_xy, atol=1e-9)


def test_station_views_refuse_mismatched_lengths() -> None:
    with pytest.raises(ValueError, match="one pose per scan"):
        station_views([LaserScan2D(0.0, points_xy=np.zeros((1, 2)))], [])


def test_interpolate_poses_between_and_beyond_the_ends() -> None:
    poses = [Pose2(0.0, 0.0, math.pi - 0.1), Pose2(2.0, 4.0, -math.pi + 0.1)]
    got = interpolate_poses([-1.0, 0.5, 1.0, 3.0], [0.0, 1.0], poses)
    assert_allclose([got[1].x, got[1].y], [1.0, 2.0])
    assert abs(abs(got[1].theta) - math.pi) < 1e-9  # the short way round, through pi
    assert_allclose([got[0].x, got[0].y, got[0].theta], [0.0, 0.0, math.pi - 0.1])
    assert_allclose([got[3].x, got[3].y], [2.0, 4.0])


def test_interpolate_poses_refuses_unsorted_times() -> None:
    with pytest.raises(ValueError, match="non-decreasing"):
        interpolate_poses([0.0], [1.0, 0.0], [Pose2(), Pose2()])
