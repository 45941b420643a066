"""``roomrec eval replay LOG``: a robot living in a real building, through the HTTP API.

Every station view of a Carmen log (every 2 m of travel), in the order the robot drove, is
sent to a fresh daemon (``roomrec serve`` on loopback, SQLite in a temporary directory, as
the demo starts it) as the robot's
``localize`` scan with no hint: the daemon searches the robot's last room and its
neighbours, merges what it recognizes, founds a room where nothing fits. The duplicate-merge
job runs every ``merge_every`` views. Each recognition is checked against the corrected
poses (:class:`RoomFrames`): a room's frame is the frame of the view that founded it (a merge
keeps the survivor's), and a recognition more than 0.5 m / 5 degrees off is *wrong*
(:mod:`roomrec_eval.truth`).

With ``odometry=True`` each scan also carries the robot's motion since its previous scan,
*simulated* from the corrected poses with noise (``odometry_noise`` of the distance as a
translation error per axis, ``odometry_noise_rad_per_m`` of heading error per metre, drawn
from a seeded generator): the logs' own ``ODOM`` lines do not line up in time with their
laser scans. Each scan carries the log's own time as ``taken_at`` (shifted to the present),
unless the log's clock cannot tell its scans apart (csail).

The evaluation itself is :func:`replay_views`: any station views with their true poses, in
driving order. ``replay`` feeds it a Carmen log's views; ``roomrec eval bag``
(:mod:`roomrec_eval.bag_eval`) a ROS bag's, cut from the bag's odometry and checked against
its ground-truth topic, their odometry the bag's own (``odometry="recorded"``).

With ``kidnap_every=N``, every N-th scan the robot is carried ``KIDNAP_M`` (20 m) or more
along its log and sends that scan with ``hint: null`` and no odometry; the report counts the
kidnaps after which its place was in the map and those after which it was recognized right
again within ``RECOVER_SCANS`` (5) scans. A scan's place is *in the map* when one room's
views cover 70 % of its cells under the corrected poses (:meth:`RoomFrames.in_map`); the
report's recall is the share of those scans recognized right.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.spatial import cKDTree

from roomrec_client import ABSENT, Client
from roomrec_core.datasets.carmen import StationView, load_station_views
from roomrec_core.geometry import Pose2
from roomrec_eval.launch import daemon_process
from roomrec_eval.truth import TRUE_MATCH_COVERAGE, error_is_wrong, pose_error


@dataclass(frozen=True)
class Recognition:
    """A recognition checked against the truth: the view, the room it named, the pose error."""

    view: int
    room_id: int
    error_m: float
    error_rad: float

    @property
    def wrong(self) -> bool:
        """More than 0.5 m / 5 degrees off (:func:`roomrec_eval.truth.error_is_wrong`)."""
        return error_is_wrong(self.error_m, self.error_rad)

    def __str__(self) -> str:
        return (
            f"view {self.view} in room {self.room_id}: off by {self.error_m:.2f} m, "
            f"{math.degrees(self.error_rad):.1f} deg"
        )


@dataclass
class RoomFrames:
    """The true frame of every room a daemon founded from a log's views: checks its answers.

    A room's frame is the frame of the view that founded it, and a merge keeps the
    survivor's: the true pose of view ``v`` in room ``r`` is ``world_from_room[r]^-1 @
    world_from_scan(v)``, a merge's true transform ``world_from_room[survivor]^-1 @
    world_from_room[absorbed]``. It also keeps the views each room holds (the view that
    founded it, the views recognized in it, the rooms merged into it), so that it can tell
    whether a view's place is already in the map (:meth:`in_map`).

    Attributes
    ----------
    world_from_room : dict of int to Pose2
        The corrected pose of each room's founding view, by room id.
    views : dict of int to list of StationView
        The views each room holds.
    """

    world_from_room: dict[int, Pose2] = field(default_factory=dict)
    views: dict[int, list[StationView]] = field(default_factory=dict)
    _trees: dict[int, cKDTree] = field(default_factory=dict)

    def _add(self, room_id: int, view: StationView) -> None:
        self.views.setdefault(room_id, []).append(view)
        self._trees.pop(room_id, None)

    def check(self, answer: Mapping[str, Any], view: StationView) -> Recognition | None:
        """Note a new room's frame, or check a recognition; None for any other outcome.

        Parameters
        ----------
        answer : mapping
            The daemon's answer to ``POST /v1/scans`` with ``view``'s points.
        view : StationView
            The view sent, with its corrected pose.
        """
        if answer["outcome"] == "new_room":
            self.world_from_room[answer["room_id"]] = view.world_from_scan
            self._add(answer["room_id"], view)
            return None
        if answer.get("founded_room_id") is not None:  # a recognition that also founded one
            self.world_from_room[answer["founded_room_id"]] = view.world_from_scan
            self._add(answer["founded_room_id"], view)
        if answer["outcome"] != "recognized":
            return None
        room_id = answer["room_id"]
        truth = self.world_from_room[room_id].inverse() @ view.world_from_scan
        error_m, error_rad = pose_error(api_pose(answer["pose"]), truth)
        found = Recognition(view.index, room_id, error_m, error_rad)
        if not found.wrong:
            self._add(room_id, view)
        return found

    def merge_error(self, merge: Mapping[str, Any]) -> tuple[float, float]:
        """How far a merge's transform (one item of ``GET /v1/admin/merges``) is off the truth."""
        survivor = self.world_from_room[merge["survivor"]]
        truth = survivor.inverse() @ self.world_from_room[merge["absorbed"]]
        return pose_error(api_pose(merge["transform"]), truth)

    def merged(self, merge: Mapping[str, Any]) -> None:
        """The absorbed room's views now belong to the survivor."""
        for view in self.views.pop(merge["absorbed"], []):
            self._add(merge["survivor"], view)
        self._trees.pop(merge["absorbed"], None)

    def in_map(self, view: StationView, *, radius_m: float = 0.3) -> bool:
        """Whether one room's views cover ``TRUE_MATCH_COVERAGE`` (70 %) of the view's cells
        under the corrected poses: its place is in the map, a recognition is due."""
        world = view.world_from_scan.apply(view.points_xy)
        for room_id, held in self.views.items():
            tree = self._trees.get(room_id)
            if tree is None:
                pts = np.concatenate([v.world_from_scan.apply(v.points_xy) for v in held])
                tree = self._trees[room_id] = cKDTree(pts)
            d, _ = tree.query(world, distance_upper_bound=radius_m)
            if float(np.mean(np.isfinite(d))) >= TRUE_MATCH_COVERAGE:
                return True
        return False


@dataclass(frozen=True)
class Answer:
    """One scan sent and what the daemon answered.

    Attributes
    ----------
    view : int
        The view's index along the drive.
    outcome : str
    room_id : int or None
    pose : Pose2 or None
        ``room_from_scan`` of a recognition.
    kidnapped : bool
        Sent with ``hint: null`` and no odometry after a kidnap.
    """

    view: int
    outcome: str
    room_id: int | None
    pose: Pose2 | None
    kidnapped: bool = False

    @classmethod
    def of(cls, view: int, answer: Mapping[str, Any], *, kidnapped: bool) -> Answer:
        """The daemon's answer to ``POST /v1/scans`` (as a dict) for view ``view``."""
        pose = answer.get("pose")
        found = None if pose is None else api_pose(pose)
        return cls(view, answer["outcome"], answer.get("room_id"), found, kidnapped)


@dataclass(frozen=True)
class ReplayReport:
    """What the daemon answered over the whole log.

    Attributes
    ----------
    log : str
        The name of the log (or bag) replayed.
    outcomes : dict of str to int
        Scans by outcome.
    recognitions : int
        Recognitions checked against the truth.
    wrong : tuple of Recognition
        Recognitions more than 0.5 m / 5 degrees off.
    merges, false_merges : int
        Merges by the job, and those whose transform is off by as much.
    rooms : int
        Active rooms at the end.
    in_map, recognized_in_map : int
        Scans whose place was already in the map when they were sent (one room's views
        covered 70 % of their cells under the corrected poses), and how many of those were
        recognized right.
    kidnaps, recovered : int
        Kidnaps after which the robot's place was in the map within 5 scans, and how many
        of those were recognized right within 5 scans (with no wrong one before).
    answers : tuple of Answer
        Every scan sent, in order.
    """

    log: str
    outcomes: dict[str, int]
    recognitions: int
    wrong: tuple[Recognition, ...]
    merges: int
    false_merges: int
    rooms: int
    in_map: int = 0
    recognized_in_map: int = 0
    kidnaps: int = 0
    recovered: int = 0
    answers: tuple[Answer, ...] = ()

    @property
    def recall(self) -> float:
        """Share of the scans whose place was in the map that were recognized right."""
        return self.recognized_in_map / self.in_map if self.in_map else 0.0


def api_pose(p: Mapping[str, Any]) -> Pose2:
    """A pose ``{x, y, theta}`` of the API as a :class:`~roomrec_core.geometry.Pose2`."""
    return Pose2(p["x"], p["y"], p["theta"])


def simulated_odometry(
    previous: StationView,
    view: StationView,
    rng: np.random.Generator,
    noise: float,
    noise_rad_per_m: float,
) -> dict[str, float]:
    """The robot's motion from ``previous`` to ``view``, with noise, as the API's ``odometry``.

    Parameters
    ----------
    previous, view : StationView
        Consecutive views; the motion is the one between their corrected poses.
    rng : numpy.random.Generator
        Draws the noise: two translation errors, then one heading error.
    noise : float
        Standard deviation of the translation error per axis, a share of the distance.
    noise_rad_per_m : float
        Standard deviation of the heading error, radians per metre of distance.
    """
    step = previous.world_from_scan.inverse() @ view.world_from_scan
    dist = math.hypot(step.x, step.y)
    dx, dy = rng.normal(0.0, noise * dist, 2)
    dth = rng.normal(0.0, noise_rad_per_m * dist)
    noisy = (step.x + dx, step.y + dy, step.theta + dth)
    return dict(zip(("x", "y", "theta"), noisy, strict=True))


@contextmanager
def _fresh_daemon() -> Iterator[Client]:
    """A client of a fresh daemon on SQLite in a temporary directory, its jobs off."""
    jobs_off = {"ROOMREC_MERGE_INTERVAL_S": "0", "ROOMREC_DECAY_INTERVAL_S": "0"}
    with (
        tempfile.TemporaryDirectory(prefix="roomrec-replay-") as work,
        daemon_process(
            db_path=Path(work) / "roomrec.db",
            log_path=Path(work) / "daemon.log",
            settings_env={**jobs_off, "ROOMREC_LOG_LEVEL": "warning"},
        ) as daemon,
        Client(daemon.base_url, timeout_s=120.0) as client,
    ):
        yield client


KIDNAP_M = 20.0  # a kidnapped robot is carried at least this far along its log
RECOVER_SCANS = 5  # and must be recognized right again within this many scans


def robot_clock(views: list[StationView]) -> list[datetime] | None:
    """Each view's ``taken_at`` from the log's clock, shifted to start now; ``None`` when the
    clock cannot tell the scans apart (csail's prints 6 significant digits: the daemon then
    bounds the motion between scans by distance alone)."""
    t = np.array([v.t_s for v in views])
    if len(t) < 2 or float(np.mean(np.diff(t) > 0)) < 0.9:
        return None
    start = datetime.now(UTC)
    return [start + timedelta(seconds=float(x - t[0])) for x in t]


def kidnap_target(views: list[StationView], i: int) -> int | None:
    """The first view after ``i`` at least ``KIDNAP_M`` from view ``i`` (``None``: none)."""
    here = views[i].world_from_scan
    for j in range(i + 1, len(views)):
        there = views[j].world_from_scan
        if math.hypot(there.x - here.x, there.y - here.y) >= KIDNAP_M:
            return j
    return None


@dataclass
class _Tally:
    """What the replay counts as it goes."""

    outcomes: Counter[str] = field(default_factory=Counter)
    wrong: list[Recognition] = field(default_factory=list)
    recognitions: int = 0
    in_map: int = 0
    recognized_in_map: int = 0
    kidnaps: list[dict[str, Any]] = field(default_factory=list)  # {at, in_map, ok}
    answers: list[Answer] = field(default_factory=list)

    def note(
        self, ans: Mapping[str, Any], checked: Recognition | None, in_map: bool, k: int
    ) -> None:
        self.outcomes[ans["outcome"]] += 1
        right = checked is not None and not checked.wrong
        if checked is not None:
            self.recognitions += 1
            if checked.wrong:
                self.wrong.append(checked)
        self.in_map += in_map
        self.recognized_in_map += in_map and right
        last = self.kidnaps[-1] if self.kidnaps else None
        if last is not None and k - last["at"] < RECOVER_SCANS:
            last["in_map"] |= in_map
            if last["ok"] is None and checked is not None:
                last["ok"] = right


OdometrySource = Literal["none", "simulated", "recorded"]
ODOMETRY_SOURCES: tuple[OdometrySource, ...] = ("none", "simulated", "recorded")


def _body(
    view: StationView,
    previous: StationView | None,
    *,
    kidnapped: bool,
    odometry: OdometrySource,
    clock: list[datetime] | None,
    rng: np.random.Generator,
    noise: tuple[float, float],
) -> dict[str, Any]:
    """The scan of ``view`` as the robot sends it: the arguments of ``Client.send_scan``."""
    body: dict[str, Any] = {"points": view.points_xy, "hint": ABSENT}
    if clock is not None:
        body["taken_at"] = clock[view.index]
    if kidnapped:  # carried elsewhere: lost, and no odometry tells how
        body["hint"] = None
    elif odometry == "simulated" and previous is not None:
        body["odometry"] = simulated_odometry(previous, view, rng, *noise)
    elif odometry == "recorded" and previous is not None and view.odometry is not None:
        body["odometry"] = view.odometry  # since views[index - 1], which ``previous`` is
    return body


def replay(
    log: str | Path,
    *,
    merge_every: int = 20,
    odometry: bool = False,
    odometry_noise: float = 0.05,
    odometry_noise_rad_per_m: float = math.radians(1.0),
    kidnap_every: int = 0,
    seed: int = 0,
    max_views: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> ReplayReport:
    """Replay ``log`` through a fresh daemon (see the module docstring): its station views
    (:func:`~roomrec_core.datasets.carmen.load_station_views`) through :func:`replay_views`,
    with odometry simulated from the corrected poses when ``odometry``."""
    return replay_views(
        load_station_views(log),
        name=Path(log).name,
        merge_every=merge_every,
        odometry="simulated" if odometry else "none",
        odometry_noise=odometry_noise,
        odometry_noise_rad_per_m=odometry_noise_rad_per_m,
        kidnap_every=kidnap_every,
        seed=seed,
        max_views=max_views,
        progress=progress,
    )


def replay_views(
    views: list[StationView],
    *,
    name: str,
    merge_every: int = 20,
    odometry: OdometrySource = "none",
    odometry_noise: float = 0.05,
    odometry_noise_rad_per_m: float = math.radians(1.0),
    kidnap_every: int = 0,
    seed: int = 0,
    max_views: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> ReplayReport:
    """Send ``views`` in driving order to a fresh daemon and check its answers.

    Parameters
    ----------
    views : list of StationView
        ``views[i].index == i``; ``world_from_scan`` is each view's true pose (the truth
        every answer is checked against), ``t_s`` its time on the robot's clock.
    name : str
        What the report calls the data (the log's or the bag's file name).
    merge_every : int
        Scans between runs of the duplicate-merge job (0: never).
    odometry : {"none", "simulated", "recorded"}
        What motion each scan carries: none, the true motion since the previous scan with
        noise (``odometry_noise`` of the distance per axis, ``odometry_noise_rad_per_m`` of
        heading per metre, drawn from ``seed``), or the views' own ``odometry`` (a bag's).
    kidnap_every : int
        Every this many scans the robot is carried ``KIDNAP_M`` along the drive (0: never).
    max_views : int, optional
        Only the first this many views: the drive stops there.
    progress : callable, optional
        Called with a line every 20 scans.
    """
    if odometry not in ODOMETRY_SOURCES:
        raise ValueError(f"odometry must be one of {ODOMETRY_SOURCES}, got {odometry!r}")
    if any(v.index != i for i, v in enumerate(views)):
        raise ValueError("views[i].index must be i: pass the views of one drive, in order")
    views = views[:max_views]
    frames, tally = RoomFrames(), _Tally()
    options = {
        "clock": robot_clock(views),
        "rng": np.random.default_rng(seed),
        "noise": (odometry_noise, odometry_noise_rad_per_m),
        "odometry": odometry,
    }
    with _fresh_daemon() as client:
        _drive(client, views, frames, tally, (merge_every, kidnap_every), options, progress, name)
        merges = [m.model_dump() for m in client.merges().data]
        false_merges = sum(error_is_wrong(*frames.merge_error(m)) for m in merges)
        rooms = client.rooms().count
    return _report(name, tally, merges=len(merges), false_merges=false_merges, rooms=rooms)


def _report(
    name: str, tally: _Tally, *, merges: int, false_merges: int, rooms: int
) -> ReplayReport:
    counted = [kd for kd in tally.kidnaps if kd["in_map"]]
    return ReplayReport(
        log=name,
        outcomes=dict(tally.outcomes),
        recognitions=tally.recognitions,
        wrong=tuple(tally.wrong),
        merges=merges,
        false_merges=false_merges,
        rooms=rooms,
        in_map=tally.in_map,
        recognized_in_map=tally.recognized_in_map,
        kidnaps=len(counted),
        recovered=sum(1 for kd in counted if kd["ok"]),
        answers=tuple(tally.answers),
    )


def _drive(
    client: Client,
    views: list[StationView],
    frames: RoomFrames,
    tally: _Tally,
    every: tuple[int, int],
    options: dict[str, Any],
    progress: Callable[[str], None] | None,
    name: str,
) -> None:
    """Send the views in driving order, running the merge job and kidnapping the robot every
    ``every = (merge_every, kidnap_every)`` scans (0: never)."""
    merge_every, kidnap_every = every
    i, k, previous, merges_seen = 0, 0, None, 0
    while i < len(views):
        k += 1
        kidnapped = bool(kidnap_every) and k % kidnap_every == 0 and previous is not None
        if kidnapped:
            assert previous is not None
            j = kidnap_target(views, previous.index)
            if j is None:
                break
            i = j
            tally.kidnaps.append({"at": k, "in_map": False, "ok": None})
        view = views[i]
        body = _body(view, previous, kidnapped=kidnapped, **options)
        in_map = frames.in_map(view)
        ans = client.send_scan("replay", **body).model_dump()
        tally.note(ans, frames.check(ans, view), in_map, k)
        tally.answers.append(Answer.of(view.index, ans, kidnapped=kidnapped))
        if merge_every and k % merge_every == 0:
            merges_seen = _merge_job(client, frames, merges_seen)
        if progress is not None and k % 20 == 0:
            progress(f"{name}: {k} scans, {len(tally.wrong)} wrong")
        previous, i = view, i + 1


def _merge_job(client: Client, frames: RoomFrames, seen: int) -> int:
    """Run the merge job; the merges it made hand their views to the survivors."""
    client.run_merge_job()
    merges = client.merges().data
    for m in merges[seen:]:
        frames.merged(m.model_dump())
    return len(merges)


def format_report(r: ReplayReport) -> str:
    """The report as a few aligned lines."""
    counts = ", ".join(f"{n} {o}" for o, n in sorted(r.outcomes.items()))
    lines = [
        f"log                          {r.log}",
        f"scans                        {sum(r.outcomes.values())} ({counts})",
        f"wrong recognitions           {len(r.wrong)} of {r.recognitions}",
        f"place in the map             {r.in_map} scans, {r.recognized_in_map} recognized right "
        f"(recall {r.recall:.2f})",
        f"kidnaps (place in the map)   {r.kidnaps}, recognized right again within "
        f"{RECOVER_SCANS} scans: {r.recovered}",
        f"merges                       {r.merges} ({r.false_merges} false)",
        f"rooms at the end             {r.rooms}",
    ]
    lines += [f"  {w}" for w in r.wrong]
    return "\n".join(lines)


def add_parser(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "replay", help="replay a Carmen log through the daemon's API, checked against the truth"
    )
    p.add_argument("log", help="path to a *-corrected.log(.gz)")
    p.add_argument(
        "--odometry",
        action="store_true",
        help="send the motion between scans, simulated from the corrected poses with noise",
    )
    add_replay_arguments(p)
    p.set_defaults(func=run)


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the replay itself (``eval replay`` and ``eval bag``)."""
    p.add_argument(
        "--merge-every", type=int, default=20, help="views between merge-job runs (0: never)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated odometry's noise")
    p.add_argument(
        "--kidnap-every",
        type=int,
        default=0,
        help=f"every N scans carry the robot {KIDNAP_M:.0f} m or more along its drive and "
        "send that scan with hint null and no odometry (0: never)",
    )
    p.add_argument(
        "--max-views", type=int, default=None, help="only the first N views (default: all)"
    )


def run(args: argparse.Namespace) -> int:
    report = replay(
        args.log,
        merge_every=args.merge_every,
        odometry=args.odometry,
        kidnap_every=args.kidnap_every,
        seed=args.seed,
        max_views=args.max_views,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(format_report(report))
    return 0
