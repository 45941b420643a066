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
laser scans.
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
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from roomrec_core.datasets.carmen import StationView, load_station_views
from roomrec_core.geometry import Pose2
from roomrec_eval.launch import daemon_process
from roomrec_eval.truth import error_is_wrong, pose_error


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
    world_from_room[absorbed]``.

    Attributes
    ----------
    world_from_room : dict of int to Pose2
        The corrected pose of each room's founding view, by room id.
    """

    world_from_room: dict[int, Pose2] = field(default_factory=dict)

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
            return None
        if answer["outcome"] != "recognized":
            return None
        room_id = answer["room_id"]
        truth = self.world_from_room[room_id].inverse() @ view.world_from_scan
        error_m, error_rad = pose_error(api_pose(answer["pose"]), truth)
        return Recognition(view.index, room_id, error_m, error_rad)

    def merge_error(self, merge: Mapping[str, Any]) -> tuple[float, float]:
        """How far a merge's transform (one item of ``GET /v1/admin/merges``) is off the truth."""
        survivor = self.world_from_room[merge["survivor"]]
        truth = survivor.inverse() @ self.world_from_room[merge["absorbed"]]
        return pose_error(api_pose(merge["transform"]), truth)


@dataclass(frozen=True)
class ReplayReport:
    """What the daemon answered over the whole log.

    Attributes
    ----------
    log : str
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
    """

    log: str
    outcomes: dict[str, int]
    recognitions: int
    wrong: tuple[Recognition, ...]
    merges: int
    false_merges: int
    rooms: int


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
def _fresh_daemon() -> Iterator[httpx.Client]:
    """A client of a fresh daemon on SQLite in a temporary directory, its jobs off."""
    jobs_off = {"ROOMREC_MERGE_INTERVAL_S": "0", "ROOMREC_DECAY_INTERVAL_S": "0"}
    with (
        tempfile.TemporaryDirectory(prefix="roomrec-replay-") as work,
        daemon_process(
            db_path=Path(work) / "roomrec.db",
            log_path=Path(work) / "daemon.log",
            settings_env={**jobs_off, "ROOMREC_LOG_LEVEL": "warning"},
        ) as daemon,
        httpx.Client(base_url=daemon.base_url, timeout=120.0) as client,
    ):
        yield client


def replay(
    log: str | Path,
    *,
    merge_every: int = 20,
    odometry: bool = False,
    odometry_noise: float = 0.05,
    odometry_noise_rad_per_m: float = math.radians(1.0),
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> ReplayReport:
    """Replay ``log`` through a fresh daemon (see the module docstring)."""
    views = load_station_views(log)
    rng = np.random.default_rng(seed)
    frames = RoomFrames()
    outcomes: Counter[str] = Counter()
    wrong: list[Recognition] = []
    recognitions = 0
    with _fresh_daemon() as client:
        for k, view in enumerate(views, start=1):
            body: dict[str, Any] = {"robot_id": "replay", "points": view.points_xy.tolist()}
            if odometry and k > 1:
                body["odometry"] = simulated_odometry(
                    views[k - 2], view, rng, odometry_noise, odometry_noise_rad_per_m
                )
            r = client.post("/v1/scans", json=body)
            r.raise_for_status()
            ans = r.json()
            outcomes[ans["outcome"]] += 1
            checked = frames.check(ans, view)
            if checked is not None:
                recognitions += 1
                if checked.wrong:
                    wrong.append(checked)
            if k % merge_every == 0:
                client.post("/v1/admin/jobs/merge-duplicates").raise_for_status()
            if progress is not None and k % 20 == 0:
                progress(f"{Path(log).name}: {k}/{len(views)} views, {len(wrong)} wrong")
        merges = client.get("/v1/admin/merges").json()["data"]
        false_merges = sum(error_is_wrong(*frames.merge_error(m)) for m in merges)
        rooms = client.get("/v1/rooms").json()["count"]
    return ReplayReport(
        log=Path(log).name,
        outcomes=dict(outcomes),
        recognitions=recognitions,
        wrong=tuple(wrong),
        merges=len(merges),
        false_merges=false_merges,
        rooms=rooms,
    )


def format_report(r: ReplayReport) -> str:
    """The report as a few aligned lines."""
    counts = ", ".join(f"{n} {o}" for o, n in sorted(r.outcomes.items()))
    lines = [
        f"log                          {r.log}",
        f"scans                        {sum(r.outcomes.values())} ({counts})",
        f"wrong recognitions           {len(r.wrong)} of {r.recognitions}",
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
    p.add_argument("--merge-every", type=int, default=20, help="views between merge-job runs")
    p.add_argument(
        "--odometry",
        action="store_true",
        help="send the motion between scans, simulated from the corrected poses with noise",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the odometry noise")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    report = replay(
        args.log,
        merge_every=args.merge_every,
        odometry=args.odometry,
        seed=args.seed,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(format_report(report))
    return 0
