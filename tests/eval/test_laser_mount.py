"""The laser's mounting from ``/tf_static``: the static transforms compose into
``base_from_laser``, and a bag whose laser is turned, upside down or off the base's origin gives
the views of the robot's frame (issue 13)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from roomrec_core.datasets.carmen import LaserScan, read_scans
from roomrec_core.geometry import Pose2
from roomrec_core.stations import LaserScan2D, StationView, station_views
from roomrec_eval import bag
from roomrec_eval.carmen_bag import (
    RANGE_MAX_M,
    RANGE_MIN_M,
    BagFormat,
    bag_times_s,
    turned_laser,
    write_bag,
)
from roomrec_eval.laser_mount import FrameError, StaticTransform, chain, mount_of
from service.cli import main

pytest.importorskip("rosbags")

N_SCANS = 220  # the first 79 station views of the intel log


def _tf(parent: str, child: str, xyz: tuple[float, float, float], rot: Rotation) -> StaticTransform:
    q = rot.as_quat()
    return StaticTransform(parent, child, xyz, (q[0], q[1], q[2], q[3]))


def _matrix(xyz: tuple[float, float, float], rot: Rotation) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot.as_matrix(), xyz
    return m


finite = st.floats(-2.0, 2.0)
xyz_st = st.tuples(finite, finite, finite)
rot_st = st.tuples(st.floats(-math.pi, math.pi), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))


@given(xyz_st, rot_st, xyz_st, rot_st)
@settings(max_examples=50, deadline=None)
def test_a_chain_composes_its_transforms_down_and_up_the_tree(
    xyz1: tuple[float, float, float],
    zyx1: tuple[float, float, float],
    xyz2: tuple[float, float, float],
    zyx2: tuple[float, float, float],
) -> None:
    r1, r2 = Rotation.from_euler("ZYX", zyx1), Rotation.from_euler("ZYX", zyx2)
    tfs = [_tf("base_link", "mount", xyz1, r1), _tf("/mount", "/laser", xyz2, r2)]
    want = _matrix(xyz1, r1) @ _matrix(xyz2, r2)  # base_from_mount @ mount_from_laser
    for parent, child, expected in (
        ("base_link", "laser", want),
        ("laser", "base_link", np.linalg.inv(want)),
    ):
        rot, t = chain(tfs, parent, child)
        assert_allclose(rot.as_matrix(), expected[:3, :3], atol=1e-9)
        assert_allclose(t, expected[:3, 3], atol=1e-9)


def test_a_level_mount_is_its_planar_pose_and_upside_down_mirrors_y() -> None:
    up = mount_of(
        [_tf("base_link", "laser", (0.2, -0.1, 0.3), Rotation.from_euler("z", 0.5))],
        "base_link",
        "laser",
    )
    assert_allclose(up.apply([[1.0, 0.0]]), Pose2(0.2, -0.1, 0.5).apply([[1.0, 0.0]]), atol=1e-12)
    flipped = Rotation.from_euler("xz", [math.pi, 0.5])  # rolled over, then turned
    down = mount_of([_tf("base_link", "laser", (0.2, -0.1, 0.3), flipped)], "base_link", "laser")
    pts = np.array([[1.0, 2.0], [-0.5, 0.25]])
    mirrored = pts * [1.0, -1.0]
    assert_allclose(down.apply(pts), Pose2(0.2, -0.1, 0.5).apply(mirrored), atol=1e-12)


def test_a_tilted_laser_and_a_missing_frame_are_refused() -> None:
    tilted = [_tf("base_link", "laser", (0.0, 0.0, 0.3), Rotation.from_euler("y", 0.3))]
    with pytest.raises(FrameError, match="tilted 17.2 degrees"):
        mount_of(tilted, "base_link", "laser")
    with pytest.raises(FrameError, match=r"joins base_link to lidar \(its frames: base_link, "):
        mount_of(tilted, "base_link", "lidar")


@pytest.fixture(scope="module")
def scans(intel_log: Path) -> list[LaserScan]:
    return read_scans(intel_log)[:N_SCANS]


def _views(path: Path, **cut: object) -> list[StationView]:
    stream = bag.read_bag(path, scan_topic="/scan", odom_topic="/odom")
    return bag.bag_views(stream, **cut)  # type: ignore[arg-type]


def _assert_same_views(got: list[StationView], want: list[StationView], atol: float) -> None:
    assert len(got) == len(want) > 60
    for g, w in zip(got, want, strict=True):
        assert g.points_xy.shape == w.points_xy.shape, g.index
        assert_allclose(g.points_xy, w.points_xy, atol=atol, rtol=0)
        assert g.world_from_scan.distance_to(w.world_from_scan) == pytest.approx((0, 0), abs=atol)


def _same(a: list[StationView], b: list[StationView]) -> bool:
    return all(
        u.points_xy.shape == v.points_xy.shape and np.allclose(u.points_xy, v.points_xy, atol=0.01)
        for u, v in zip(a, b, strict=True)
    )


def _turned_mount(turn_rad: float, *, upside_down: bool) -> list[StaticTransform]:
    """base_footprint -> base_link -> laser_mount -> laser: heights, a turn split in two, and
    (upside down) a roll of pi; the laser's origin above the base's."""
    turned = Rotation.from_euler("z", 0.4)
    rest = Rotation.from_euler("xz", [math.pi if upside_down else 0.0, turn_rad - 0.4])
    return [
        _tf("base_footprint", "base_link", (0.0, 0.0, 0.1), Rotation.identity()),
        _tf("base_link", "laser_mount", (0.0, 0.0, 0.3), turned),
        _tf("laser_mount", "laser", (0.0, 0.0, 0.05), rest),
    ]


@pytest.mark.parametrize(
    ("fmt", "upside_down", "base_frame"),
    [("mcap", False, None), ("rosbag1", True, "base_footprint"), ("sqlite3", True, "base_link")],
)
def test_a_turned_laser_gives_the_unmounted_bags_views(
    fmt: BagFormat,
    upside_down: bool,
    base_frame: str | None,
    scans: list[LaserScan],
    tmp_path: Path,
) -> None:
    """The turned laser's beams point where the unmounted one's do in the robot's frame
    (:func:`turned_laser`), so through /tf_static its views are the unmounted bag's."""
    laser, turn = turned_laser(1.1, n_beams=len(scans[0].ranges_m), upside_down=upside_down)
    suffix = ".bag" if fmt == "rosbag1" else ""
    plain = write_bag(tmp_path / f"plain{suffix}", scans, fmt=fmt)
    mounted = write_bag(
        tmp_path / f"mounted{suffix}",
        scans,
        fmt=fmt,
        laser=laser,
        static_transforms=_turned_mount(turn, upside_down=upside_down),
    )
    _assert_same_views(_views(mounted, base_frame=base_frame), _views(plain), atol=1e-6)
    unplaced = _views(mounted, base_from_laser=Pose2(0.0, 0.0, 0.0))  # --laser-pose 0 0 0
    assert not _same(unplaced, _views(plain)), "the mount must matter for this test to tell"


def _as_sent(scans: list[LaserScan]) -> list[LaserScan2D]:
    """The scans as their LaserScan messages carry them (float32 fields), in the laser frame."""
    f32 = np.float32
    return [
        LaserScan2D(
            t,
            ranges_m=s.ranges_m.astype(f32).astype(np.float64),
            angle_min_rad=float(f32(-math.pi / 2)),
            angle_increment_rad=float(f32(math.pi / 180)),
            range_min_m=float(f32(RANGE_MIN_M)),
            range_max_m=float(f32(RANGE_MAX_M)),
        )
        for s, t in zip(scans, bag_times_s(scans), strict=True)
    ]


def test_a_laser_off_the_base_gives_the_views_of_the_robots_frame(
    scans: list[LaserScan], tmp_path: Path
) -> None:
    """The log's laser mounted 0.25 m ahead, 0.1 m right and turned 0.3 rad on the robot: the
    odometry is the base's, and the views are the stream cut in the base frame."""
    laser_on_base = Pose2(0.25, -0.1, 0.3)
    path = write_bag(
        tmp_path / "offset",
        scans,
        fmt="mcap",
        static_transforms=[
            _tf("base_link", "laser", (0.25, -0.1, 0.2), Rotation.from_euler("z", 0.3))
        ],
        laser_on_base=laser_on_base,
    )
    base_poses = [s.world_from_scan @ laser_on_base.inverse() for s in scans]
    want = station_views(_as_sent(scans), base_poses, base_from_laser=laser_on_base)
    _assert_same_views(_views(path), want, atol=1e-6)
    # the base moves otherwise than the laser when the robot turns: other stations
    laser_frame = station_views(_as_sent(scans), [s.world_from_scan for s in scans])
    assert [v.t_s for v in want] != [v.t_s for v in laser_frame]


def _import_dry(path: Path, *args: str) -> int:
    return main(["import", "bag", str(path), "--dry-run", *args])


def test_a_laser_tf_static_cannot_place_is_refused(
    scans: list[LaserScan], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    elsewhere = [_tf("base_link", "camera", (0.1, 0.0, 0.5), Rotation.identity())]
    path = write_bag(tmp_path / "camera-only", scans[:40], fmt="mcap", static_transforms=elsewhere)
    assert _import_dry(path) == 2
    err = capsys.readouterr().err
    assert "no chain of /tf_static transforms joins base_link to laser" in err
    assert "(its frames: base_link, camera)" in err and "--laser-pose" in err
    assert _import_dry(path, "--laser-pose", "0.1", "0", "0") == 0  # placed by hand
    plain = write_bag(tmp_path / "plain", scans[:40], fmt="mcap")
    assert _import_dry(plain, "--base-frame", "base_link") == 2
    assert "the bag has no /tf_static to place the laser frame laser" in capsys.readouterr().err
