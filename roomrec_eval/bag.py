"""``roomrec import bag PATH``: a robot's own ROS bag, cut into station views, sent to a daemon.

The bag (rosbag1 ``.bag``, rosbag2 with SQLite3 or MCAP storage, read with the pure-Python
``rosbags`` library: ``pip install 'roomrec[bags]'``, :mod:`roomrec_eval.bag_reader`) holds
``sensor_msgs/msg/LaserScan`` on ``--scan-topic`` and ``nav_msgs/msg/Odometry`` on
``--odom-topic`` (REP-103). Each scan keeps its ``angle_min``/``angle_increment`` geometry;
NaN, infinite and out-of-range readings are dropped; the scans go into the robot's base frame
(through ``/tf_static`` when the bag has it, :mod:`roomrec_eval.laser_mount`, or
``--laser-pose``); the odometry pose is interpolated at each scan's time (``header.stamp``,
else the bag's record time). :func:`roomrec_core.stations.station_views` cuts the stream into
views every ``--spacing-m`` of travel, and they go to the daemon in order, each with the
odometry since the previous view and its time as ``taken_at``. ``roomrec eval bag``
(:mod:`roomrec_eval.bag_eval`) reads and cuts a bag the same way (:class:`Cut`).

The whole bag is read and checked before anything is sent: a bag that cannot be imported
(missing topic, wrong message type, truncated or corrupt file, no valid range, a laser that
``/tf_static`` cannot place) is a :class:`BagError`, exit code 2 and nothing sent.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

from roomrec_client import ApiError, Client, ServerUnavailable
from roomrec_core.geometry import Pose2
from roomrec_core.stations import LaserScan2D, StationView, interpolate_poses, station_views
from roomrec_eval.bag_reader import BagError, BagStream, read_bag
from roomrec_eval.laser_mount import FrameError, Mount, frame_name, mount_of

__all__ = ["BagError", "BagStream", "Cut", "bag_views", "laser_mounts", "read_bag", "send_views"]


def bag_views(
    stream: BagStream,
    *,
    spacing_m: float = 2.0,
    window_m: float = 3.0,
    view_range_m: float = 16.0,
    base_from_laser: Pose2 | None = None,
    base_frame: str | None = None,
    span_s: tuple[float, float] | None = None,
) -> list[StationView]:
    """Cut a bag's stream into station views with the odometry between them.

    The scans are put into the robot's base frame first (:func:`laser_mounts`), so that the
    views are the robot's whatever the laser's mounting. Scans outside the time span of the
    odometry (which cannot be interpolated), or of ``span_s`` when given, are left out.

    Parameters
    ----------
    stream : BagStream
    spacing_m, window_m, view_range_m : float
        The cut (:func:`roomrec_core.stations.station_views`): travel between stations,
        travel gathered before and after one, the range of a view; metres.
    base_from_laser, base_frame
        Where the laser sits (:func:`laser_mounts`).
    span_s : (float, float), optional
        Only the scans within these times (seconds since the epoch).

    Raises
    ------
    BagError
        When no scan falls within the time span, every range is invalid, or the laser cannot
        be placed on the robot.
    """
    t0, t1 = float(stream.odom_t_s[0]), float(stream.odom_t_s[-1])
    if span_s is not None:
        t0, t1 = max(t0, span_s[0]), min(t1, span_s[1])
    keep = [k for k, s in enumerate(stream.scans) if t0 <= s.t_s <= t1]
    if not keep:
        raise BagError(
            f"no scan falls within the odometry's time span ({t0:.3f} to {t1:.3f} s); "
            "are the topics from the same run?"
        )
    if sum(len(stream.scans[k].points()) for k in keep) == 0:
        raise BagError(
            f"every range of the {len(keep)} scans is invalid (NaN, inf or outside "
            "[range_min, range_max)): nothing to see"
        )
    mounts = laser_mounts(stream, base_from_laser=base_from_laser, base_frame=base_frame)
    frames = stream.scan_frames or ("",) * len(stream.scans)
    scans = [in_base_frame(stream.scans[k], mounts[frames[k]]) for k in keep]
    poses = interpolate_poses([s.t_s for s in scans], stream.odom_t_s, stream.odom)
    return station_views(
        scans, poses, spacing_m=spacing_m, window_m=window_m, view_range_m=view_range_m
    )


def laser_mounts(
    stream: BagStream, *, base_from_laser: Pose2 | None = None, base_frame: str | None = None
) -> dict[str, Mount | None]:
    """Where each laser frame of the scans sits on the robot (None: at the base's origin).

    ``base_from_laser``, when given, places every scan. Otherwise a bag with ``/tf_static``
    places each scan's ``header.frame_id`` on ``base_frame`` (by default the odometry's
    ``child_frame_id``, else ``base_link``) through its static transforms
    (:func:`roomrec_eval.laser_mount.mount_of`); a scan in the base frame itself, or with no
    frame, needs none. A bag without ``/tf_static`` has its laser at the base's origin.

    Raises
    ------
    BagError
        When the static transforms cannot place a laser frame on the base (no chain, a tilted
        scan plane), or ``base_frame`` is asked for and the bag has no ``/tf_static``.
    """
    frames = set(stream.scan_frames) or {""}
    if base_from_laser is not None:
        return {f: Mount.from_pose(base_from_laser) for f in frames}
    base = frame_name(base_frame or stream.base_frame or "base_link")
    out: dict[str, Mount | None] = {f: None for f in frames}
    lasers = sorted(f for f in frames if f and f != base)
    if not stream.static_transforms:
        if base_frame is not None and lasers:
            raise BagError(
                f"the bag has no /tf_static to place the laser frame {lasers[0]} on {base}; "
                "pass --laser-pose X Y THETA, or leave out --base-frame"
            )
        return out
    for laser in lasers:
        try:
            out[laser] = mount_of(stream.static_transforms, base, laser)
        except FrameError as exc:
            raise BagError(f"{exc}; pass --base-frame or --laser-pose X Y THETA") from exc
    return out


def in_base_frame(scan: LaserScan2D, mount: Mount | None) -> LaserScan2D:
    """``scan``'s points in the robot's base frame (``scan`` itself when ``mount`` is None)."""
    if mount is None:
        return scan
    return LaserScan2D(scan.t_s, points_xy=mount.apply(scan.points()))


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
    add_cut_arguments(p)
    p.add_argument("--robot-id", default="r1", help="the robot_id of the scans")
    p.add_argument("--url", default="http://127.0.0.1:8080", help="the daemon")
    p.add_argument("--api-key", default=None, help="sent as Authorization: Bearer <key>")
    p.add_argument("--mode", default="localize", choices=["localize", "query", "new_room"])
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


def add_cut_arguments(p: argparse.ArgumentParser) -> None:
    """The bag, its topics, where its laser sits and the cut: ``import bag`` and ``eval bag``
    read a bag alike (:class:`Cut`)."""
    p.add_argument("path", help="a .bag file or a rosbag2 directory")
    p.add_argument("--scan-topic", default="/scan", help="sensor_msgs/msg/LaserScan topic")
    p.add_argument("--odom-topic", default="/odom", help="nav_msgs/msg/Odometry topic")
    p.add_argument("--spacing-m", type=float, default=2.0, help="travel between views (m)")
    p.add_argument("--window-m", type=float, default=3.0, help="travel pasted into a view (m)")
    p.add_argument("--view-range-m", type=float, default=16.0, help="range of a view (m)")
    p.add_argument(
        "--base-frame",
        default=None,
        help="the robot's frame the scans go into through /tf_static (REP-105: base_link or "
        "base_footprint); default: the odometry's child_frame_id, else base_link",
    )
    p.add_argument(
        "--laser-pose",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "THETA"),
        help="the laser in the robot's frame (m, m, rad), instead of /tf_static; without "
        "either, the laser is at the odometry's origin",
    )


@dataclass(frozen=True)
class Cut:
    """How a bag becomes station views: the cut and where the laser sits (:func:`bag_views`).

    Attributes
    ----------
    spacing_m, window_m, view_range_m : float
        Travel between stations, travel gathered before and after one, a view's range.
    base_from_laser : Pose2, optional
        The laser on the robot, instead of ``/tf_static``.
    base_frame : str, optional
        The robot's frame the scans go into through ``/tf_static``.
    """

    spacing_m: float = 2.0
    window_m: float = 3.0
    view_range_m: float = 16.0
    base_from_laser: Pose2 | None = None
    base_frame: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Cut:
        """The cut the options of :func:`add_cut_arguments` ask for."""
        laser = Pose2(*args.laser_pose) if args.laser_pose is not None else None
        return cls(args.spacing_m, args.window_m, args.view_range_m, laser, args.base_frame)

    def views(
        self, stream: BagStream, *, span_s: tuple[float, float] | None = None
    ) -> list[StationView]:
        """:func:`bag_views` of ``stream`` with this cut."""
        return bag_views(
            stream,
            spacing_m=self.spacing_m,
            window_m=self.window_m,
            view_range_m=self.view_range_m,
            base_from_laser=self.base_from_laser,
            base_frame=self.base_frame,
            span_s=span_s,
        )


def load_views(args: argparse.Namespace) -> list[StationView]:
    """Read the bag of ``args`` and cut it (BagError when it cannot be imported)."""
    stream = read_bag(args.path, scan_topic=args.scan_topic, odom_topic=args.odom_topic)
    return Cut.from_args(args).views(stream)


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
