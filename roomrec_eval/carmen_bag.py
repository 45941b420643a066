"""A Carmen log written as a ROS bag: data with a known truth for ``roomrec import bag``.

Each ``FLASER`` reading becomes a ``sensor_msgs/msg/LaserScan`` (``angle_min = -pi/2`` and the
log's 1 or 0.5 degree step, :func:`roomrec_core.datasets.carmen.beam_angles_rad`; range limits
0.05 and 50 m as :func:`~roomrec_core.datasets.carmen.scan_points` reads them) and its
corrected pose a ``nav_msgs/msg/Odometry`` at the same time, so the bag's station views are
the log's (up to the messages' float32 ranges). Written with the ``rosbags`` writers:
rosbag1, rosbag2 with SQLite3 or MCAP storage. The tests and ``bench/bag_import.py`` use it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from roomrec_core.datasets.carmen import LaserScan

BagFormat = Literal["rosbag1", "sqlite3", "mcap"]
BAG_FORMATS: tuple[BagFormat, ...] = ("rosbag1", "sqlite3", "mcap")
RANGE_MIN_M = 0.05
RANGE_MAX_M = 50.0


def bag_times_s(scans: Sequence[LaserScan], *, min_step_s: float = 1e-3) -> list[float]:
    """The scans' log times made increasing (a bag's stamps are; Carmen's logger clock steps
    back now and then): each at least ``min_step_s`` after the previous one."""
    times: list[float] = []
    for s in scans:
        times.append(s.t_s if not times else max(s.t_s, times[-1] + min_step_s))
    return times


def _stamp(types: dict[str, Any], t_s: float, *, ros1: bool) -> Any:
    sec = int(math.floor(t_s))
    nsec = int(round((t_s - sec) * 1e9))
    stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=min(nsec, 999_999_999))
    header = types["std_msgs/msg/Header"]
    extra = {"seq": 0} if ros1 else {}
    return header(stamp=stamp, frame_id="laser", **extra)


def laser_message(types: dict[str, Any], scan: LaserScan, t_s: float, *, ros1: bool) -> Any:
    """``sensor_msgs/msg/LaserScan`` of a ``FLASER`` reading (its ranges as float32)."""
    n = len(scan.ranges_m)
    step = math.pi / (n - n % 2)
    return types["sensor_msgs/msg/LaserScan"](
        header=_stamp(types, t_s, ros1=ros1),
        angle_min=-math.pi / 2,
        angle_max=-math.pi / 2 + (n - 1) * step,
        angle_increment=step,
        time_increment=0.0,
        scan_time=0.0,
        range_min=RANGE_MIN_M,
        range_max=RANGE_MAX_M,
        ranges=np.asarray(scan.ranges_m, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def odometry_message(types: dict[str, Any], scan: LaserScan, t_s: float, *, ros1: bool) -> Any:
    """``nav_msgs/msg/Odometry`` of a reading's corrected pose (REP-103, yaw about z)."""
    p = scan.world_from_scan
    geo = "geometry_msgs/msg/"
    pose = types[geo + "Pose"](
        position=types[geo + "Point"](x=p.x, y=p.y, z=0.0),
        orientation=types[geo + "Quaternion"](
            x=0.0, y=0.0, z=math.sin(p.theta / 2), w=math.cos(p.theta / 2)
        ),
    )
    zero = types[geo + "Vector3"](x=0.0, y=0.0, z=0.0)
    return types["nav_msgs/msg/Odometry"](
        header=_stamp(types, t_s, ros1=ros1),
        child_frame_id="base_link",
        pose=types[geo + "PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=types[geo + "TwistWithCovariance"](
            twist=types[geo + "Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
        ),
    )


def write_bag(
    path: str | Path,
    scans: Sequence[LaserScan],
    *,
    fmt: BagFormat,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    laser: Any = laser_message,
) -> Path:
    """Write ``scans`` as a bag at ``path`` (a ``.bag`` file for rosbag1, else a directory).

    ``laser`` builds each LaserScan message (``laser(types, scan, t_s, ros1=...)``): tests pass
    one that spoils the ranges.
    """
    from rosbags.typesys import Stores, get_typestore

    path, ros1 = Path(path), fmt == "rosbag1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    with _writer(path, fmt) as writer:
        scan_c = writer.add_connection(scan_topic, "sensor_msgs/msg/LaserScan", typestore=store)
        odom_c = writer.add_connection(odom_topic, "nav_msgs/msg/Odometry", typestore=store)
        for scan, t_s in zip(scans, bag_times_s(scans), strict=True):
            ns = int(round(t_s * 1e9))
            msg = odometry_message(store.types, scan, t_s, ros1=ros1)
            writer.write(odom_c, ns, serialize(msg, "nav_msgs/msg/Odometry"))
            msg = laser(store.types, scan, t_s, ros1=ros1)
            writer.write(scan_c, ns, serialize(msg, "sensor_msgs/msg/LaserScan"))
    return path


def _writer(path: Path, fmt: BagFormat) -> Any:
    if fmt == "rosbag1":
        from rosbags.rosbag1 import Writer as Writer1

        return Writer1(path)
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
    return Writer2(path, version=9, storage_plugin=plugin)
