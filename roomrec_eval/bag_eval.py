"""``roomrec eval bag PATH``: the replay evaluation of a robot's own bag with a ground truth.

The bag is read and cut as ``roomrec import bag`` reads it (:mod:`roomrec_eval.bag`: the scans
in the robot's base frame through ``/tf_static``, a station view every ``--spacing-m`` of
travel, cut along the bag's odometry), and it must also hold a ground-truth pose topic
(``--truth-topic``: ``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped`` or
``PoseWithCovarianceStamped``, ``--truth-type odometry|pose``): the robot's base in a fixed
world frame, interpolated at each view's time. Only the scans within both the odometry's and
the truth's time span are used. The views then go through the one replay evaluation
(:func:`roomrec_eval.replay.replay_views`: a fresh daemon, the views in order as the robot's
``localize`` scans, the merge job every ``--merge-every`` views, every recognition and merge
checked against the truth, the same report as ``roomrec eval replay``), each carrying the
bag's own odometry since the previous view (``--odometry bag``), none, or the true motion with
noise as ``eval replay --odometry`` simulates it.

A bag that cannot be evaluated (no truth topic or one of another type: the message lists the
bag's topics; and every case ``roomrec import bag`` refuses) exits 2 before any daemon starts.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from roomrec_core.stations import StationView, interpolate_poses
from roomrec_eval.bag import Cut, add_cut_arguments
from roomrec_eval.bag_reader import TRUTH_TYPES, BagError, BagStream, read_bag
from roomrec_eval.replay import (
    OdometrySource,
    ReplayReport,
    add_replay_arguments,
    format_report,
    replay_views,
)

ODOMETRY_CHOICES: dict[str, OdometrySource] = {
    "bag": "recorded",
    "none": "none",
    "simulated": "simulated",
}


def truth_views(stream: BagStream, cut: Cut | None = None) -> list[StationView]:
    """The bag's station views (cut as ``import bag`` cuts them), each with its true pose as
    ``world_from_scan``: the truth topic interpolated at the view's time.

    Raises
    ------
    BagError
        When the stream has no truth, or no scan falls within the truth's time span (and
        every case :func:`roomrec_eval.bag.bag_views` refuses).
    """
    truth = stream.truth
    if truth is None or len(truth.t_s) == 0:
        raise BagError("the stream has no ground truth; read the bag with a truth topic")
    views = (cut or Cut()).views(stream, span_s=(float(truth.t_s[0]), float(truth.t_s[-1])))
    poses = interpolate_poses([v.t_s for v in views], truth.t_s, truth.poses)
    return [replace(v, world_from_scan=p) for v, p in zip(views, poses, strict=True)]


def read_truth_views(
    path: str | Path,
    *,
    truth_topic: str,
    truth_type: str | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    cut: Cut | None = None,
) -> list[StationView]:
    """Read a bag with its truth topic (:func:`roomrec_eval.bag_reader.read_bag`) and cut it
    into :func:`truth_views`."""
    stream = read_bag(
        path,
        scan_topic=scan_topic,
        odom_topic=odom_topic,
        truth_topic=truth_topic,
        truth_type=truth_type,
    )
    return truth_views(stream, cut)


def replay_bag(
    path: str | Path,
    *,
    truth_topic: str,
    truth_type: str | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    cut: Cut | None = None,
    odometry: OdometrySource = "recorded",
    **replay_options: Any,
) -> ReplayReport:
    """Replay a bag with a ground truth through a fresh daemon (see the module docstring).

    Parameters
    ----------
    path, truth_topic, truth_type, scan_topic, odom_topic, cut
        The bag and how to read and cut it (:func:`read_truth_views`).
    odometry : {"recorded", "none", "simulated"}
        What motion each scan carries: the bag's own odometry by default.
    **replay_options
        ``merge_every``, ``kidnap_every``, ``seed``, ``max_views``, ``progress``, ... of
        :func:`roomrec_eval.replay.replay_views`.

    Raises
    ------
    BagError
        Before any daemon starts, when the bag cannot be evaluated.
    """
    views = read_truth_views(
        path,
        truth_topic=truth_topic,
        truth_type=truth_type,
        scan_topic=scan_topic,
        odom_topic=odom_topic,
        cut=cut,
    )
    return replay_views(views, name=Path(path).name, odometry=odometry, **replay_options)


def add_parser(sub: Any) -> None:
    """Register ``roomrec eval bag`` on the ``eval`` sub-command parsers ``sub``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "bag",
        help="replay a ROS bag with a ground-truth pose topic through the daemon's API",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    add_cut_arguments(p)
    p.add_argument(
        "--truth-topic",
        default="/ground_truth",
        help="the ground-truth pose topic: the robot's base in a fixed world frame",
    )
    p.add_argument(
        "--truth-type",
        choices=sorted(TRUTH_TYPES),
        default=None,
        help="odometry: nav_msgs/msg/Odometry; pose: geometry_msgs/msg/PoseStamped or "
        "PoseWithCovarianceStamped (default: any of them)",
    )
    p.add_argument(
        "--odometry",
        choices=sorted(ODOMETRY_CHOICES),
        default="bag",
        help="what motion each scan carries: the bag's odometry since the previous view "
        "(default), none, or the true motion with noise (as eval replay --odometry)",
    )
    add_replay_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """The ``roomrec eval bag`` command: 0 done, 2 a bag that cannot be evaluated."""
    try:
        report = replay_bag(
            args.path,
            truth_topic=args.truth_topic,
            truth_type=args.truth_type,
            scan_topic=args.scan_topic,
            odom_topic=args.odom_topic,
            cut=Cut.from_args(args),
            odometry=ODOMETRY_CHOICES[args.odometry],
            merge_every=args.merge_every,
            kidnap_every=args.kidnap_every,
            seed=args.seed,
            max_views=args.max_views,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
    except BagError as exc:
        print(f"roomrec eval bag: {exc}", file=sys.stderr, flush=True)
        return 2
    print(format_report(report))
    return 0
