"""A Carmen log written as a ROS bag: data with a known truth for ``roomrec import bag``.

Each ``FLASER`` reading becomes a ``sensor_msgs/msg/LaserScan`` (``angle_min = -pi/2`` and the
log's 1 or 0.5 degree step, :func:`roomrec_core.datasets.carmen.beam_angles_rad`; range limits
0.05 and 50 m as :func:`~roomrec_core.datasets.carmen.scan_points` reads them) and its
corrected pose a ``nav_msgs/msg/Odometry`` at the same time, so the bag's station views are
the log's (up to the messages' float32 ranges and angles). Optionally the corrected pose goes
on a ground-truth topic as well (``Odometry``, ``PoseStamped`` or ``PoseWithCovarianceStamped``),
and ``/tf_static`` places the laser on the robot: either a laser turned (and upside down) on
the robot whose beams point where the log's do in the robot's frame (:func:`turned_laser`: the
views are the log's), or the log's laser itself mounted off the base's origin
(``laser_on_base``: the odometry is then the base's pose, ``world_from_laser @
laser_on_base^-1``). Written with the ``rosbags`` writers: rosbag1, rosbag2 with SQLite3 or
MCAP storage. The tests and ``bench/bag_import.py`` use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from roomrec_core.datasets.carmen import LaserScan
from roomrec_core.geometry import Pose2
from roomrec_eval.laser_mount import StaticTransform

BagFormat = Literal["rosbag1", "sqlite3", "mcap"]
BAG_FORMATS: tuple[BagFormat, ...] = ("rosbag1", "sqlite3", "mcap")
RANGE_MIN_M = 0.05
RANGE_MAX_M = 50.0
SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
POSE_COV_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF_TYPE = "tf2_msgs/msg/TFMessage"
LASER_FRAME = "laser"
BASE_FRAME = "base_link"

LaserBuilder = Callable[..., Any]  # laser(types, scan, t_s, *, ros1) -> LaserScan message


def bag_times_s(scans: Sequence[LaserScan], *, min_step_s: float = 1e-3) -> list[float]:
    """The scans' log times made increasing (a bag's stamps are; Carmen's logger clock steps
    back now and then): each at least ``min_step_s`` after the previous one."""
    times: list[float] = []
    for s in scans:
        times.append(s.t_s if not times else max(s.t_s, times[-1] + min_step_s))
    return times


def _header(types: dict[str, Any], t_s: float, frame_id: str, *, ros1: bool) -> Any:
    sec = int(math.floor(t_s))
    nsec = int(round((t_s - sec) * 1e9))
    stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=min(nsec, 999_999_999))
    extra = {"seq": 0} if ros1 else {}
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id, **extra)


def laser_message(types: dict[str, Any], scan: LaserScan, t_s: float, *, ros1: bool) -> Any:
    """``sensor_msgs/msg/LaserScan`` of a ``FLASER`` reading (its ranges as float32)."""
    n = len(scan.ranges_m)
    step = math.pi / (n - n % 2)
    return types[SCAN_TYPE](
        header=_header(types, t_s, LASER_FRAME, ros1=ros1),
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


def turned_laser(
    turn_rad: float, *, n_beams: int, upside_down: bool = False
) -> tuple[LaserBuilder, float]:
    """A laser turned by about ``turn_rad`` on the robot (and upside down), seeing what the
    log's laser sees: its beams point where the log's do in the robot's frame.

    Turned by ``turn``, beam ``i`` points at ``angle_min - turn + i * step`` in its own frame;
    upside down, its frame's y axis points down, so it sweeps the other way: its beam ``j``
    is the log's beam ``n - 1 - j``. The messages store ``angle_min`` as float32, so the turn
    returned is the exact one that stored ``angle_min`` gives: with it as the mounting's yaw,
    the beams in the robot's frame are the log's to float64 rounding.

    Parameters
    ----------
    turn_rad : float
        About how far the laser is turned about the robot's z axis, radians.
    n_beams : int
        The log's beams per reading (every reading must have them).
    upside_down : bool
        Mounted upside down (rolled by pi about its x axis).

    Returns
    -------
    laser : callable
        Builds each LaserScan message, as :func:`laser_message` does.
    turn_rad : float
        The mounting's exact yaw.
    """
    f32 = np.float32
    step = float(f32(math.pi / (n_beams - n_beams % 2)))
    first = float(f32(-math.pi / 2))  # the log's beam 0 in the robot's frame, as stored
    if upside_down:  # robot bearing = turn - laser bearing; laser beam j = log beam n - 1 - j
        angle_min = float(f32(turn_rad - first - (n_beams - 1) * step))
        turn = first + angle_min + (n_beams - 1) * step
    else:  # robot bearing = turn + laser bearing
        angle_min = float(f32(first - turn_rad))
        turn = first - angle_min

    def laser(types: dict[str, Any], scan: LaserScan, t_s: float, *, ros1: bool) -> Any:
        if len(scan.ranges_m) != n_beams:
            raise ValueError(f"every reading must have {n_beams} beams, not {len(scan.ranges_m)}")
        msg = laser_message(types, scan, t_s, ros1=ros1)
        msg.angle_min = angle_min
        msg.angle_max = angle_min + (n_beams - 1) * step
        if upside_down:
            msg.ranges = np.ascontiguousarray(msg.ranges[::-1])
        return msg

    return laser, turn


def _pose(types: dict[str, Any], p: Pose2) -> Any:
    geo = "geometry_msgs/msg/"
    return types[geo + "Pose"](
        position=types[geo + "Point"](x=p.x, y=p.y, z=0.0),
        orientation=types[geo + "Quaternion"](
            x=0.0, y=0.0, z=math.sin(p.theta / 2), w=math.cos(p.theta / 2)
        ),
    )


def pose_message(
    types: dict[str, Any], msgtype: str, p: Pose2, t_s: float, frame_id: str, *, ros1: bool
) -> Any:
    """A planar pose as ``msgtype``: ``nav_msgs/msg/Odometry`` (of ``base_link``, REP-103,
    yaw about z), ``geometry_msgs/msg/PoseStamped`` or ``PoseWithCovarianceStamped``."""
    geo = "geometry_msgs/msg/"
    header = _header(types, t_s, frame_id, ros1=ros1)
    if msgtype == POSE_TYPE:
        return types[msgtype](header=header, pose=_pose(types, p))
    with_cov = types[geo + "PoseWithCovariance"](pose=_pose(types, p), covariance=np.zeros(36))
    if msgtype == POSE_COV_TYPE:
        return types[msgtype](header=header, pose=with_cov)
    zero = types[geo + "Vector3"](x=0.0, y=0.0, z=0.0)
    return types[ODOM_TYPE](
        header=header,
        child_frame_id=BASE_FRAME,
        pose=with_cov,
        twist=types[geo + "TwistWithCovariance"](
            twist=types[geo + "Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
        ),
    )


def tf_message(types: dict[str, Any], transforms: Sequence[StaticTransform], *, ros1: bool) -> Any:
    """``tf2_msgs/msg/TFMessage`` of ``transforms`` (stamped at time 0, as static ones are)."""
    geo = "geometry_msgs/msg/"
    out = []
    for tf in transforms:
        x, y, z = tf.translation_m
        qx, qy, qz, qw = tf.rotation_xyzw
        transform = types[geo + "Transform"](
            translation=types[geo + "Vector3"](x=x, y=y, z=z),
            rotation=types[geo + "Quaternion"](x=qx, y=qy, z=qz, w=qw),
        )
        header = _header(types, 0.0, tf.parent, ros1=ros1)
        out.append(
            types[geo + "TransformStamped"](
                header=header, child_frame_id=tf.child, transform=transform
            )
        )
    return types[TF_TYPE](transforms=out)


def write_bag(
    path: str | Path,
    scans: Sequence[LaserScan],
    *,
    fmt: BagFormat,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    laser: LaserBuilder = laser_message,
    truth_topic: str | None = None,
    truth_type: str = ODOM_TYPE,
    static_transforms: Sequence[StaticTransform] = (),
    laser_on_base: Pose2 | None = None,
) -> Path:
    """Write ``scans`` as a bag at ``path`` (a ``.bag`` file for rosbag1, else a directory).

    Parameters
    ----------
    laser : callable
        Builds each LaserScan message (``laser(types, scan, t_s, ros1=...)``): tests pass one
        that spoils the ranges, or a :func:`turned_laser`.
    truth_topic, truth_type : str, optional
        Also write the robot's corrected pose there as ``truth_type`` (in frame ``map``).
    static_transforms : sequence of StaticTransform
        Written once on ``/tf_static`` before the first scan.
    laser_on_base : Pose2, optional
        The log's laser sits here on the robot: the poses written are the base's.
    """
    from rosbags.typesys import Stores, get_typestore

    path, ros1 = Path(path), fmt == "rosbag1"
    store = _typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE, get_typestore)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    laser_from_base = laser_on_base.inverse() if laser_on_base is not None else Pose2(0, 0, 0)
    times = bag_times_s(scans)
    with _writer(path, fmt) as writer:
        scan_c = writer.add_connection(scan_topic, SCAN_TYPE, typestore=store)
        odom_c = writer.add_connection(odom_topic, ODOM_TYPE, typestore=store)
        truth_c = None
        if truth_topic is not None:
            truth_c = writer.add_connection(truth_topic, truth_type, typestore=store)
        if static_transforms:
            tf_c = writer.add_connection("/tf_static", TF_TYPE, typestore=store)
            msg = tf_message(store.types, static_transforms, ros1=ros1)
            writer.write(tf_c, int(round(times[0] * 1e9)) - 1, serialize(msg, TF_TYPE))
        for scan, t_s in zip(scans, times, strict=True):
            ns = int(round(t_s * 1e9))
            base = scan.world_from_scan @ laser_from_base
            msg = pose_message(store.types, ODOM_TYPE, base, t_s, "odom", ros1=ros1)
            writer.write(odom_c, ns, serialize(msg, ODOM_TYPE))
            if truth_c is not None:
                msg = pose_message(store.types, truth_type, base, t_s, "map", ros1=ros1)
                writer.write(truth_c, ns, serialize(msg, truth_type))
            msg = laser(store.types, scan, t_s, ros1=ros1)
            writer.write(scan_c, ns, serialize(msg, SCAN_TYPE))
    return path


def _typestore(which: Any, get_typestore: Callable[[Any], Any]) -> Any:
    """The message types of ``which``, with ``tf2_msgs/msg/TFMessage`` (ROS 1's store lacks
    it; a ROS 1 bag carries its definition)."""
    store = get_typestore(which)
    if TF_TYPE not in store.types:
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_TYPE))
    return store


def _writer(path: Path, fmt: BagFormat) -> Any:
    if fmt == "rosbag1":
        from rosbags.rosbag1 import Writer as Writer1

        return Writer1(path)
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
    return Writer2(path, version=9, storage_plugin=plugin)
