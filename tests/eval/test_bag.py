"""``roomrec import bag`` and ``roomrec eval bag``: real bags (rosbag1, rosbag2 SQLite3 and
MCAP, written with the rosbags writers from the committed intel log) give the log's station
views and import into a live daemon, and bad bags are refused with exit code 2 before anything
is sent. That a bag replays as ``roomrec eval replay`` replays its log is
``test_bag_replay.py``."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from roomrec_client import Client
from roomrec_core.datasets.carmen import LaserScan, read_scans
from roomrec_core.geometry import wrap_angle
from roomrec_core.stations import LaserScan2D, StationView, interpolate_poses, station_views
from roomrec_eval import bag
from roomrec_eval.bag_eval import truth_views
from roomrec_eval.bag_reader import BagError, PoseTrack
from roomrec_eval.carmen_bag import (
    BAG_FORMATS,
    RANGE_MAX_M,
    RANGE_MIN_M,
    BagFormat,
    bag_times_s,
    laser_message,
    write_bag,
)
from service.cli import main

pytest.importorskip("rosbags")

N_SCANS = 220  # the first 79 station views of the intel log


@pytest.fixture(scope="module")
def scans(intel_log: Path) -> list[LaserScan]:
    return read_scans(intel_log)[:N_SCANS]


def _bag_path(root: Path, fmt: BagFormat) -> Path:
    return root / ("intel.bag" if fmt == "rosbag1" else f"intel-{fmt}")


@pytest.fixture(scope="module")
def bags(scans: list[LaserScan], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    return {fmt: write_bag(_bag_path(root, fmt), scans, fmt=fmt) for fmt in BAG_FORMATS}


def _as_sent(scans: list[LaserScan]) -> list[StationView]:
    """The log's views cut from what a LaserScan message carries (float32 fields)."""
    f32: Callable[[float], float] = lambda v: float(np.float32(v))  # noqa: E731
    stream = [
        LaserScan2D(
            t,
            ranges_m=s.ranges_m.astype(np.float32).astype(np.float64),
            angle_min_rad=f32(-math.pi / 2),
            angle_increment_rad=f32(math.pi / 180),
            range_min_m=f32(RANGE_MIN_M),
            range_max_m=f32(RANGE_MAX_M),
        )
        for s, t in zip(scans, bag_times_s(scans), strict=True)
    ]
    return station_views(stream, [s.world_from_scan for s in scans])


def _views(path: Path) -> list[StationView]:
    return bag.bag_views(bag.read_bag(path, scan_topic="/scan", odom_topic="/odom"))


@pytest.mark.parametrize("fmt", BAG_FORMATS)
def test_a_bag_gives_the_logs_station_views_and_poses(
    fmt: str, bags: dict[str, Path], scans: list[LaserScan]
) -> None:
    got, want = _views(bags[fmt]), _as_sent(scans)
    assert len(got) == len(want) > 60
    for g, w in zip(got, want, strict=True):
        assert g.points_xy.shape == w.points_xy.shape
        assert_allclose(g.points_xy, w.points_xy, atol=1e-9, rtol=0)
        assert_allclose(
            [g.world_from_scan.x, g.world_from_scan.y],
            [w.world_from_scan.x, w.world_from_scan.y],
            atol=1e-9,
            rtol=0,
        )
        assert abs(wrap_angle(g.world_from_scan.theta - w.world_from_scan.theta)) < 1e-9
        assert g.t_s == pytest.approx(w.t_s, abs=1e-6)
    assert got[0].odometry is None and all(v.odometry is not None for v in got[1:])


def _import(*args: str) -> int:
    # nothing listens on port 9: a bag that sent anything would fail with a connection error
    return main(["import", "bag", *args, "--url", "http://127.0.0.1:9"])


def test_dry_run_writes_the_views_as_json_lines(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _import(str(bags["rosbag1"]), "--dry-run") == 0
    lines = capsys.readouterr().out.splitlines()
    records = [json.loads(line) for line in lines]
    views = _views(bags["rosbag1"])
    assert len(records) == len(views)
    assert records[1]["odometry"] is not None and len(records[1]["points"]) > 50


def test_a_missing_topic_lists_the_bags_topics(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _import(str(bags["sqlite3"]), "--scan-topic", "/base_scan") == 2
    err = capsys.readouterr().err
    assert "no topic /base_scan" in err
    assert "/scan (sensor_msgs/msg/LaserScan)" in err and "/odom (nav_msgs/msg/Odometry)" in err


def test_a_wrong_message_type_is_refused(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _import(str(bags["mcap"]), "--scan-topic", "/odom") == 2
    assert "carries nav_msgs/msg/Odometry, not sensor_msgs/msg/LaserScan" in capsys.readouterr().err


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize("fmt", BAG_FORMATS)
def test_a_truncated_bag_is_refused(
    fmt: BagFormat, scans: list[LaserScan], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_bag(_bag_path(tmp_path, fmt), scans[:40], fmt=fmt)
    storage = path if fmt == "rosbag1" else next(p for p in path.iterdir() if p.suffix != ".yaml")
    _truncate(storage)
    assert _import(str(path)) == 2
    assert "cannot be read as a ROS bag" in capsys.readouterr().err


def test_scans_with_every_range_invalid_are_refused(
    scans: list[LaserScan], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def blind(types: dict[str, Any], scan: LaserScan, t_s: float, *, ros1: bool) -> Any:
        msg = laser_message(types, scan, t_s, ros1=ros1)
        msg.ranges = np.where(np.arange(len(msg.ranges)) % 2, np.nan, np.inf).astype(np.float32)
        return msg

    path = write_bag(tmp_path / "blind.bag", scans[:40], fmt="rosbag1", laser=blind)
    assert _import(str(path)) == 2
    assert "every range of the 40 scans is invalid" in capsys.readouterr().err


def _eval(*args: str) -> int:
    # a bag eval refused starts no daemon: the bag is read and checked first
    return main(["eval", "bag", *args])


def test_eval_bag_without_the_truth_topic_lists_the_bags_topics(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _eval(str(bags["rosbag1"]), "--truth-topic", "/ground_truth") == 2
    err = capsys.readouterr().err
    assert "roomrec eval bag: the bag has no topic /ground_truth" in err
    assert "/scan (sensor_msgs/msg/LaserScan)" in err and "/odom (nav_msgs/msg/Odometry)" in err


def test_eval_bag_refuses_a_truth_topic_of_another_type(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _eval(str(bags["sqlite3"]), "--truth-topic", "/scan") == 2
    err = capsys.readouterr().err
    assert "topic /scan carries sensor_msgs/msg/LaserScan, not nav_msgs/msg/Odometry or " in err
    assert "the bag's topics: /odom (nav_msgs/msg/Odometry), /scan" in err
    assert _eval(str(bags["mcap"]), "--truth-topic", "/odom", "--truth-type", "pose") == 2
    err = capsys.readouterr().err
    assert "topic /odom carries nav_msgs/msg/Odometry, not geometry_msgs/msg/PoseStamped or " in err


@pytest.mark.slow
def test_eval_bag_prints_the_replays_report(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """These bags' odometry is the corrected poses: it serves as the truth topic too."""
    assert _eval(str(bags["mcap"]), "--truth-topic", "/odom", "--max-views", "12") == 0
    out = capsys.readouterr().out
    assert "log                          intel-mcap" in out
    assert "scans                        12 (" in out
    assert "wrong recognitions           0 of " in out


def test_the_truth_is_interpolated_at_the_views_times_within_its_span(
    bags: dict[str, Path],
) -> None:
    """A truth topic at a third of the scans' rate, over the middle of the run only: the views
    are cut from the scans within its span, each at the truth interpolated at its time."""
    stream = bag.read_bag(bags["mcap"], scan_topic="/scan", odom_topic="/odom")
    t, poses = stream.odom_t_s[50:170:3], stream.odom[50:170:3]
    sparse = replace(stream, truth=PoseTrack(t, poses))
    views = truth_views(sparse)
    assert len(views) > 20 and all(t[0] <= v.t_s <= t[-1] for v in views)
    at = interpolate_poses([v.t_s for v in views], t, poses)
    for v, p in zip(views, at, strict=True):
        assert v.world_from_scan.distance_to(p) == (0.0, 0.0)
    cut = bag.bag_views(stream, span_s=(float(t[0]), float(t[-1])))
    assert [v.t_s for v in views] == [v.t_s for v in cut]
    with pytest.raises(BagError, match="no ground truth"):
        truth_views(stream)


def test_a_missing_bag_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _import(str(tmp_path / "nowhere.bag")) == 2
    assert "no bag at" in capsys.readouterr().err


@pytest.mark.slow
def test_the_command_imports_a_bag_into_a_live_daemon(
    bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from roomrec_eval.launch import daemon_process

    with daemon_process(db_path=tmp_path / "r.db", log_path=tmp_path / "d.log") as daemon:
        code = main(
            ["import", "bag", str(bags["rosbag1"]), "--url", daemon.base_url, "--robot-id", "intel"]
        )
        assert code == 0
        rooms = Client(daemon.base_url).rooms().count
    out = capsys.readouterr()
    assert "79 views sent" in out.out and "recognized" in out.out
    assert "views:" in out.err  # progress lines
    assert 1 <= rooms < 79


def test_the_ros2_bridge_imports_without_ros_and_says_what_it_needs() -> None:
    import runpy

    bridge = runpy.run_path(str(Path(__file__).resolve().parents[2] / "examples/ros2_bridge.py"))
    if bridge["rclpy"] is None:
        with pytest.raises(SystemExit, match="needs ROS 2"):
            bridge["main"]()


def test_the_ros2_bridge_puts_the_scans_on_the_robot_through_tf_static() -> None:
    import runpy

    from roomrec_eval.laser_mount import FrameError, StaticTransform

    bridge = runpy.run_path(str(Path(__file__).resolve().parents[2] / "examples/ros2_bridge.py"))
    on_robot = bridge["laser_on_robot"]
    # the laser 0.2 m ahead of the base, turned to look backwards (yaw pi), 0.3 m up
    static = [StaticTransform("base_link", "laser", (0.2, 0.0, 0.3), (0.0, 0.0, 1.0, 0.0))]
    np.testing.assert_allclose(
        on_robot(static, "base_link", "laser").apply([[1.0, 0.0]]), [[-0.8, 0.0]], atol=1e-9
    )
    np.testing.assert_allclose(
        on_robot([], "base_link", "/base_link").apply([[1.0, 2.0]]), [[1.0, 2.0]]
    )
    with pytest.raises(
        FrameError, match="no chain of /tf_static transforms joins base_link to laser"
    ):
        on_robot([], "base_link", "laser")
