"""``roomrec import bag PATH``: a robot's own ROS bag, cut into station views, sent to a daemon.

The bag (rosbag1 ``.bag``, rosbag2 with SQLite3 or MCAP storage, read with the pure-Python
``rosbags`` library: ``pip install 'roomrec[bags]'``) holds ``sensor_msgs/msg/LaserScan`` on
``--scan-topic`` and ``nav_msgs/msg/Odometry`` on ``--odom-topic`` (REP-103). Each scan keeps
its ``angle_min``/``angle_increment`` geometry; NaN, infinite and out-of-range readings are
dropped; the odometry pose is interpolated at each scan's time (``header.stamp``, else the
bag's record time). :func:`roomrec_core.stations.station_views` cuts the stream into views
every ``--spacing-m`` of travel, and they go to the daemon in order, each with the odometry
since the previous view and its time as ``taken_at``.

The whole bag is read and checked before anything is sent: a bag that cannot be imported
(missing topic, wrong message type, truncated or corrupt file, no valid range) is a
:class:`BagError`, exit code 2 and nothing sent.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from roomrec_client import ApiError, Client, ServerUnavailable
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.stations import LaserScan2D, StationView, interpolate_poses, station_views

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"


class BagError(ValueError):
    """A bag that cannot be imported; the message says why and what the bag holds."""


@dataclass(frozen=True)
class BagStream:
    """What a bag holds for the import: the scans and the odometry, in time order.

    Attributes
    ----------
    scans : list of LaserScan2D
        The laser scans (times in seconds since the epoch).
    odom_t_s : ndarray, shape (n,)
        Times of the odometry poses, seconds since the epoch.
    odom : list of Pose2
        ``odom_from_base`` at those times.
    """

    scans: list[LaserScan2D]
    odom_t_s: FloatArray
    odom: list[Pose2]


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
    """The planar pose of a ``nav_msgs/msg/Odometry`` (``pose.pose``, REP-103)."""
    p = msg.pose.pose
    return Pose2(float(p.position.x), float(p.position.y), yaw_of(p.orientation))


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


def _connections(reader: Any, topic: str, msgtype: str, what: str) -> list[Any]:
    """The connections of ``topic``; a BagError naming the bag's topics if it is not there or
    carries another type."""
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        raise BagError(
            f"the bag has no topic {topic}; pass {what} one of its topics: "
            f"{_topics(reader.connections)}"
        )
    wrong = sorted({c.msgtype for c in found if c.msgtype != msgtype})
    if wrong:
        raise BagError(f"topic {topic} carries {', '.join(wrong)}, not {msgtype}")
    return found


def read_bag(path: str | Path, *, scan_topic: str, odom_topic: str) -> BagStream:
    """Read the scans and the odometry of a bag (see the module docstring).

    Raises
    ------
    BagError
        When the bag is missing, unreadable (truncated, corrupt), lacks a topic or carries
        another message type on it, or holds no scan or no odometry.
    """
    path = _reader_path(Path(path))
    if not path.exists():
        raise BagError(f"no bag at {path}; pass a .bag file or a rosbag2 directory")
    try:
        scans, odom = _read_messages(path, scan_topic, odom_topic)
    except BagError:
        raise
    except ImportError as exc:
        raise BagError("reading bags needs rosbags: pip install 'roomrec[bags]'") from exc
    except Exception as exc:  # the readers raise many kinds on a truncated or corrupt bag
        raise BagError(f"{path} cannot be read as a ROS bag ({type(exc).__name__}: {exc})") from exc
    if not scans:
        raise BagError(f"no LaserScan message on {scan_topic}")
    if not odom:
        raise BagError(f"no Odometry message on {odom_topic}")
    odom.sort(key=lambda tp: tp[0])
    scans.sort(key=lambda s: s.t_s)
    return BagStream(scans, np.array([t for t, _ in odom]), [p for _, p in odom])


def _read_messages(
    path: Path, scan_topic: str, odom_topic: str
) -> tuple[list[LaserScan2D], list[tuple[float, Pose2]]]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    scans: list[LaserScan2D] = []
    odom: list[tuple[float, Pose2]] = []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        laser = _connections(reader, scan_topic, SCAN_TYPE, "--scan-topic")
        wheels = _connections(reader, odom_topic, ODOM_TYPE, "--odom-topic")
        for conn, record_ns, raw in reader.messages(connections=laser + wheels):
            msg = reader.deserialize(raw, conn.msgtype)
            t_s = _stamp_s(msg, record_ns)
            if conn.topic == scan_topic:
                scans.append(scan_of(msg, t_s))
            else:
                odom.append((t_s, pose_of(msg)))
    return scans, odom


def bag_views(
    stream: BagStream,
    *,
    spacing_m: float = 2.0,
    window_m: float = 3.0,
    view_range_m: float = 16.0,
    base_from_laser: Pose2 | None = None,
) -> list[StationView]:
    """Cut a bag's stream into station views with the odometry between them.

    Scans outside the time span of the odometry (which cannot be interpolated) are left out.

    Raises
    ------
    BagError
        When no scan falls within the odometry's time span, or every range is invalid.
    """
    t0, t1 = float(stream.odom_t_s[0]), float(stream.odom_t_s[-1])
    scans = [s for s in stream.scans if t0 <= s.t_s <= t1]
    if not scans:
        raise BagError(
            f"no scan falls within the odometry's time span ({t0:.3f} to {t1:.3f} s); "
            "are the topics from the same run?"
        )
    if sum(len(s.points()) for s in scans) == 0:
        raise BagError(
            f"every range of the {len(scans)} scans is invalid (NaN, inf or outside "
            "[range_min, range_max)): nothing to see"
        )
    poses = interpolate_poses([s.t_s for s in scans], stream.odom_t_s, stream.odom)
    return station_views(
        scans,
        poses,
        spacing_m=spacing_m,
        window_m=window_m,
        view_range_m=view_range_m,
        base_from_laser=base_from_laser,
    )


def view_records(views: list[StationView]) -> Iterator[dict[str, Any]]:
    """The views as JSON-ready records (``--dry-run`` writes them, one a line)."""
    for v in views:
        odo = v.odometry
        yield {
            "index": v.index,
            "t_s": v.t_s,
            "pose": {
                "x": v.world_from_scan.x,
                "y": v.world_from_scan.y,
                "theta": v.world_from_scan.theta,
            },
            "odometry": None if odo is None else {"x": odo.x, "y": odo.y, "theta": odo.theta},
            "points": v.points_xy.tolist(),
        }


@dataclass
class ImportReport:
    """What the daemon answered to an import.

    Attributes
    ----------
    answers : list of dict
        The answer to each view, in order (``ScanOut`` as a dict; ``{"outcome": "error",
        "status": code, "detail": ...}`` for a view the daemon refused).
    elapsed_s : float
        Wall time of the sending, seconds.
    """

    answers: list[dict[str, Any]] = field(default_factory=list)
    elapsed_s: float = 0.0

    @property
    def outcomes(self) -> Counter[str]:
        return Counter(a["outcome"] for a in self.answers)

    def summary(self) -> str:
        counts = ", ".join(f"{n} {o}" for o, n in sorted(self.outcomes.items())) or "nothing"
        rate = len(self.answers) / self.elapsed_s if self.elapsed_s > 0 else 0.0
        return f"{len(self.answers)} views sent in {self.elapsed_s:.1f} s ({rate:.1f}/s): {counts}"


def clock_of(views: list[StationView], how: str, now: datetime | None = None) -> list[Any]:
    """Each view's ``taken_at``: the bag's own time (``bag``), the bag's time shifted so that
    the first view is now (``shifted``: an old bag within the daemon's clock-skew bound, the
    intervals kept), or none (``none``: the daemon's clock)."""
    if how == "none" or not views:
        return [None] * len(views)
    if how == "bag":
        return [datetime.fromtimestamp(v.t_s, UTC) for v in views]
    start = now or datetime.now(UTC)
    return [start + timedelta(seconds=v.t_s - views[0].t_s) for v in views]


def send_views(
    client: Client,
    views: list[StationView],
    *,
    robot_id: str,
    mode: str = "localize",
    taken_at: str = "shifted",
    progress_every: int = 20,
    say: Callable[[str], None] | None = None,
) -> ImportReport:
    """Send ``views`` in order, each with the odometry since the previous one and its time.

    A view the daemon refuses (4xx) is noted and the import goes on; a 503 is retried after
    the daemon's ``Retry-After`` (up to 5 times).
    """
    report, clock = ImportReport(), clock_of(views, taken_at)
    t0 = time.perf_counter()
    for k, view in enumerate(views, start=1):
        fields = {"mode": mode, "odometry": view.odometry, "taken_at": clock[k - 1]}
        report.answers.append(_send(client, robot_id, view, fields))
        if say is not None and (k % progress_every == 0 or k == len(views)):
            report.elapsed_s = time.perf_counter() - t0
            say(f"{k}/{len(views)} views: {report.summary().split(': ', 1)[1]}")
    report.elapsed_s = time.perf_counter() - t0
    return report


def _send(
    client: Client, robot_id: str, view: StationView, fields: dict[str, Any]
) -> dict[str, Any]:
    for attempt in range(6):
        try:
            return client.send_scan(robot_id, points=view.points_xy, **fields).model_dump()
        except ServerUnavailable as exc:
            if attempt == 5:
                raise
            time.sleep(exc.retry_after if exc.retry_after is not None else 1.0)
        except ApiError as exc:
            return {"outcome": "error", "status": exc.status_code, "detail": exc.detail}
    raise AssertionError("unreachable")


def add_parser(sub: Any) -> None:
    """Register ``roomrec import bag`` on the sub-command parsers ``sub``."""
    imp = sub.add_parser("import", help="bring a robot's own data: ROS bags")
    imp_sub = imp.add_subparsers(dest="import_command", required=True)
    p: argparse.ArgumentParser = imp_sub.add_parser(
        "bag",
        help="cut a ROS bag (rosbag1, rosbag2 SQLite3 or MCAP) into station views, send them",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument("path", help="a .bag file or a rosbag2 directory")
    p.add_argument("--scan-topic", default="/scan", help="sensor_msgs/msg/LaserScan topic")
    p.add_argument("--odom-topic", default="/odom", help="nav_msgs/msg/Odometry topic")
    p.add_argument("--robot-id", default="r1", help="the robot_id of the scans")
    p.add_argument("--url", default="http://127.0.0.1:8080", help="the daemon")
    p.add_argument("--api-key", default=None, help="sent as Authorization: Bearer <key>")
    p.add_argument("--mode", default="localize", choices=["localize", "query", "new_room"])
    p.add_argument("--spacing-m", type=float, default=2.0, help="travel between views (m)")
    p.add_argument("--window-m", type=float, default=3.0, help="travel pasted into a view (m)")
    p.add_argument("--view-range-m", type=float, default=16.0, help="range of a view (m)")
    p.add_argument(
        "--laser-pose",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "THETA"),
        help="the laser in the robot's frame (m, m, rad); default: at the odometry's origin",
    )
    p.add_argument(
        "--taken-at",
        default="shifted",
        choices=["shifted", "bag", "none"],
        help="each view's time: the bag's, shifted so the first is now (default; the daemon "
        "refuses times over ROOMREC_MAX_CLOCK_SKEW_S off its clock), the bag's own, or none",
    )
    p.add_argument("--progress-every", type=int, default=20, help="views between progress lines")
    p.add_argument("--dry-run", action="store_true", help="write the views as JSON lines instead")
    p.set_defaults(func=run)


def load_views(args: argparse.Namespace) -> list[StationView]:
    """Read the bag of ``args`` and cut it (BagError when it cannot be imported)."""
    stream = read_bag(args.path, scan_topic=args.scan_topic, odom_topic=args.odom_topic)
    laser = Pose2(*args.laser_pose) if args.laser_pose is not None else None
    return bag_views(
        stream,
        spacing_m=args.spacing_m,
        window_m=args.window_m,
        view_range_m=args.view_range_m,
        base_from_laser=laser,
    )


def run(args: argparse.Namespace) -> int:
    """The ``roomrec import bag`` command: 0 done, 2 a bag that cannot be imported."""

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        views = load_views(args)
    except BagError as exc:
        say(f"roomrec import bag: {exc}")
        return 2
    say(f"{args.path}: {len(views)} station views (every {args.spacing_m:g} m of travel)")
    if args.dry_run:
        for record in view_records(views):
            print(json.dumps(record))
        return 0
    with Client(args.url, api_key=args.api_key) as client:
        report = send_views(
            client,
            views,
            robot_id=args.robot_id,
            mode=args.mode,
            taken_at=args.taken_at,
            progress_every=args.progress_every,
            say=say,
        )
    print(report.summary())
    return 0
