"""Reading a robot's ROS bag: its laser scans, odometry, ground truth and laser mounting.

The bag (rosbag1 ``.bag``, rosbag2 with SQLite3 or MCAP storage, read with the pure-Python
``rosbags`` library: ``pip install 'roomrec[bags]'``) holds ``sensor_msgs/msg/LaserScan`` on
the scan topic and ``nav_msgs/msg/Odometry`` on the odometry topic (REP-103). Optionally a
ground-truth pose topic (``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped`` or
``geometry_msgs/msg/PoseWithCovarianceStamped``: the robot's base in a fixed world frame, as a
motion-capture system or an offline SLAM run gives it), and ``/tf_static``
(``tf2_msgs/msg/TFMessage``), which places the laser on the robot
(:mod:`roomrec_eval.laser_mount`). Each message's time is its ``header.stamp``, else the
bag's record time. The whole bag is read in one pass; a bag that cannot be used (missing,
truncated or corrupt, lacking a topic or carrying another type on it) is a :class:`BagError`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.stations import LaserScan2D
from roomrec_eval.laser_mount import StaticTransform, frame_name

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
POSE_COV_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_STATIC_TOPIC = "/tf_static"
TRUTH_TYPES = {"odometry": (ODOM_TYPE,), "pose": (POSE_TYPE, POSE_COV_TYPE)}


class BagError(ValueError):
    """A bag that cannot be imported; the message says why and what the bag holds."""


@dataclass(frozen=True)
class PoseTrack:
    """Timestamped planar poses in time order: ``t_s`` (seconds since the epoch), ``poses``."""

    t_s: FloatArray
    poses: list[Pose2]

    @classmethod
    def of(cls, stamped: list[tuple[float, Pose2]]) -> PoseTrack:
        stamped = sorted(stamped, key=lambda tp: tp[0])
        return cls(np.array([t for t, _ in stamped], dtype=np.float64), [p for _, p in stamped])


@dataclass(frozen=True)
class BagStream:
    """What a bag holds for roomrec, in time order.

    Attributes
    ----------
    scans : list of LaserScan2D
        The laser scans (times in seconds since the epoch).
    odom_t_s : ndarray, shape (n,)
        Times of the odometry poses, seconds since the epoch.
    odom : list of Pose2
        ``odom_from_base`` at those times.
    scan_frames : tuple of str
        Each scan's ``header.frame_id`` (the laser's frame), as the scans are ordered.
    base_frame : str
        The odometry's ``child_frame_id`` (the robot's base; empty when the bag does not say).
    static_transforms : tuple of StaticTransform
        What ``/tf_static`` holds (empty without it).
    truth : PoseTrack or None
        The ground-truth topic's poses (``world_from_base``), when one was asked for.
    """

    scans: list[LaserScan2D]
    odom_t_s: FloatArray
    odom: list[Pose2]
    scan_frames: tuple[str, ...] = ()
    base_frame: str = ""
    static_transforms: tuple[StaticTransform, ...] = ()
    truth: PoseTrack | None = None


def yaw_of(q: Any) -> float:
    """The heading (rotation about z, radians) of a quaternion with ``x, y, z, w``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _stamp_s(msg: Any, record_ns: int) -> float:
    stamp = msg.header.stamp
    sec = getattr(stamp, "sec", 0)
    nsec = getattr(stamp, "nanosec", getattr(stamp, "nsec", 0))
    return float(sec) + float(nsec) * 1e-9 if (sec or nsec) else record_ns * 1e-9


def scan_of(msg: Any, t_s: float) -> LaserScan2D:
    """A ``sensor_msgs/msg/LaserScan`` as a :class:`LaserScan2D` (its own beam geometry)."""
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    return LaserScan2D(
        t_s,
        ranges_m=ranges,
        angle_min_rad=float(msg.angle_min),
        angle_increment_rad=float(msg.angle_increment),
        range_min_m=float(msg.range_min),
        range_max_m=float(msg.range_max),
    )


def pose_of(msg: Any) -> Pose2:
    """The planar pose of a ``nav_msgs/msg/Odometry`` or a ``geometry_msgs`` pose message
    (``PoseStamped``: ``pose``; ``PoseWithCovarianceStamped`` and ``Odometry``: ``pose.pose``)."""
    p = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
    return Pose2(float(p.position.x), float(p.position.y), yaw_of(p.orientation))


def static_transforms_of(msg: Any) -> list[StaticTransform]:
    """The ``geometry_msgs/msg/TransformStamped`` of a ``tf2_msgs/msg/TFMessage``."""
    out = []
    for tf in msg.transforms:
        t, q = tf.transform.translation, tf.transform.rotation
        out.append(
            StaticTransform(
                tf.header.frame_id,
                tf.child_frame_id,
                (float(t.x), float(t.y), float(t.z)),
                (float(q.x), float(q.y), float(q.z), float(q.w)),
            )
        )
    return out


def _reader_path(path: Path) -> Path:
    """rosbag2 is a directory; a ``.db3``/``.mcap`` file beside a ``metadata.yaml`` is too."""
    if (
        path.is_file()
        and path.suffix in {".db3", ".mcap"}
        and (path.parent / "metadata.yaml").is_file()
    ):
        return path.parent
    return path


def _topics(connections: list[Any]) -> str:
    listed = sorted({(c.topic, c.msgtype) for c in connections})
    return ", ".join(f"{t} ({m})" for t, m in listed) or "none"


def _connections(reader: Any, topic: str, msgtypes: Sequence[str], what: str) -> list[Any]:
    """The connections of ``topic``; a BagError naming the bag's topics if it is not there or
    carries another type."""
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        raise BagError(
            f"the bag has no topic {topic}; pass {what} one of its topics: "
            f"{_topics(reader.connections)}"
        )
    wrong = sorted({c.msgtype for c in found if c.msgtype not in msgtypes})
    if wrong:
        raise BagError(
            f"topic {topic} carries {', '.join(wrong)}, not {' or '.join(msgtypes)}; "
            f"the bag's topics: {_topics(reader.connections)}"
        )
    return found


def read_bag(
    path: str | Path,
    *,
    scan_topic: str,
    odom_topic: str,
    truth_topic: str | None = None,
    truth_type: str | None = None,
) -> BagStream:
    """Read the scans, the odometry, ``/tf_static`` and the truth of a bag (module docstring).

    Parameters
    ----------
    path : str or Path
        A ``.bag`` file, a rosbag2 directory, or the ``.db3``/``.mcap`` file in one.
    scan_topic, odom_topic : str
        The ``LaserScan`` and ``Odometry`` topics.
    truth_topic : str, optional
        A ground-truth pose topic to read as well.
    truth_type : {"odometry", "pose"}, optional
        What the truth topic must carry (``Odometry``; ``PoseStamped`` or
        ``PoseWithCovarianceStamped``); any of the three when None.

    Raises
    ------
    BagError
        When the bag is missing, unreadable (truncated, corrupt), lacks a topic or carries
        another message type on it, or holds no scan, no odometry or no truth.
    """
    path = _reader_path(Path(path))
    if not path.exists():
        raise BagError(f"no bag at {path}; pass a .bag file or a rosbag2 directory")
    if truth_type is not None and truth_type not in TRUTH_TYPES:
        raise BagError(f"truth_type must be one of {sorted(TRUTH_TYPES)}, got {truth_type!r}")
    topics = _Topics(scan_topic, odom_topic, truth_topic, truth_type)
    try:
        got = _read_messages(path, topics)
    except BagError:
        raise
    except ImportError as exc:
        raise BagError("reading bags needs rosbags: pip install 'roomrec[bags]'") from exc
    except Exception as exc:  # the readers raise many kinds on a truncated or corrupt bag
        raise BagError(f"{path} cannot be read as a ROS bag ({type(exc).__name__}: {exc})") from exc
    return got.stream(topics)


@dataclass(frozen=True)
class _Topics:
    scan: str
    odom: str
    truth: str | None
    truth_type: str | None

    def truth_types(self) -> tuple[str, ...]:
        if self.truth_type is None:
            return (*TRUTH_TYPES["odometry"], *TRUTH_TYPES["pose"])
        return TRUTH_TYPES[self.truth_type]


@dataclass
class _Messages:
    """What one pass over the bag collected."""

    scans: list[tuple[LaserScan2D, str]] = field(default_factory=list)
    odom: list[tuple[float, Pose2]] = field(default_factory=list)
    truth: list[tuple[float, Pose2]] = field(default_factory=list)
    static: list[StaticTransform] = field(default_factory=list)
    base_frame: str = ""

    def add(self, topics: _Topics, topic: str, msg: Any, t_s: float) -> None:
        if topic == topics.scan:
            self.scans.append((scan_of(msg, t_s), frame_name(msg.header.frame_id)))
        if topic == topics.odom:
            self.odom.append((t_s, pose_of(msg)))
            self.base_frame = self.base_frame or frame_name(msg.child_frame_id)
        if topic == topics.truth:  # may be the odometry's topic too
            self.truth.append((t_s, pose_of(msg)))
        if topic == TF_STATIC_TOPIC:
            self.static.extend(static_transforms_of(msg))

    def stream(self, topics: _Topics) -> BagStream:
        if not self.scans:
            raise BagError(f"no LaserScan message on {topics.scan}")
        if not self.odom:
            raise BagError(f"no Odometry message on {topics.odom}")
        if topics.truth is not None and not self.truth:
            raise BagError(f"no pose message on {topics.truth}")
        scans = sorted(self.scans, key=lambda sf: sf[0].t_s)
        odom = PoseTrack.of(self.odom)
        return BagStream(
            [s for s, _ in scans],
            odom.t_s,
            odom.poses,
            scan_frames=tuple(f for _, f in scans),
            base_frame=self.base_frame,
            static_transforms=tuple(self.static),
            truth=PoseTrack.of(self.truth) if topics.truth is not None else None,
        )


def _read_messages(path: Path, topics: _Topics) -> _Messages:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    got = _Messages()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        wanted = _connections(reader, topics.scan, (SCAN_TYPE,), "--scan-topic")
        wanted += _connections(reader, topics.odom, (ODOM_TYPE,), "--odom-topic")
        if topics.truth is not None:
            wanted += _connections(reader, topics.truth, topics.truth_types(), "--truth-topic")
        if any(c.topic == TF_STATIC_TOPIC for c in reader.connections):
            wanted += _connections(reader, TF_STATIC_TOPIC, (TF_TYPE,), "")
        wanted = list({id(c): c for c in wanted}.values())
        for conn, record_ns, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp_s = _stamp_s(msg, record_ns) if conn.topic != TF_STATIC_TOPIC else 0.0
            got.add(topics, conn.topic, msg, stamp_s)
    return got
