"""``roomrec eval replay LOG``: a robot living in a real building, through the HTTP API.

Every station view of a Carmen log (every 2 m of travel), in the order the robot drove, is
sent to a fresh daemon (``roomrec serve`` on loopback, SQLite in a temporary directory, as
the demo starts it) as the robot's
``localize`` scan with no hint: the daemon searches the robot's last room and its
neighbours, merges what it recognizes, founds a room where nothing fits. The duplicate-merge
job runs every ``merge_every`` views. Each recognition is checked against the corrected
poses: a room's frame is the frame of the view that founded it (a merge keeps the survivor's),
and a recognition more than 0.5 m / 5 degrees off is *wrong*.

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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from roomrec_core.datasets.carmen import load_station_views
from roomrec_core.geometry import Pose2
from roomrec_eval.carmen import MAX_ERROR_M, MAX_ERROR_RAD
from roomrec_eval.launch import daemon_process


@dataclass(frozen=True)
class Wrong:
    """A recognition off the truth."""

    view: int
    room_id: int
    error_m: float
    error_rad: float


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
    wrong : tuple of Wrong
        Recognitions more than 0.5 m / 5 degrees off.
    merges, false_merges : int
        Merges by the job, and those whose transform is off by as much.
    rooms : int
        Active rooms at the end.
    """

    log: str
    outcomes: dict[str, int]
    recognitions: int
    wrong: tuple[Wrong, ...]
    merges: int
    false_merges: int
    rooms: int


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
    world_from_room: dict[int, Pose2] = {}
    outcomes: Counter[str] = Counter()
    wrong: list[Wrong] = []
    recognitions = 0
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
        for k, view in enumerate(views, start=1):
            body: dict[str, Any] = {"robot_id": "replay", "points": view.points_xy.tolist()}
            if odometry and k > 1:
                step = views[k - 2].world_from_scan.inverse() @ view.world_from_scan
                dist = math.hypot(step.x, step.y)
                dx, dy = rng.normal(0.0, odometry_noise * dist, 2)
                dth = rng.normal(0.0, odometry_noise_rad_per_m * dist)
                noisy = (step.x + dx, step.y + dy, step.theta + dth)
                body["odometry"] = dict(zip(("x", "y", "theta"), noisy, strict=True))
            r = client.post("/v1/scans", json=body)
            r.raise_for_status()
            ans = r.json()
            outcomes[ans["outcome"]] += 1
            if ans["outcome"] == "new_room":
                world_from_room[ans["room_id"]] = view.world_from_scan
            elif ans["outcome"] == "recognized":
                recognitions += 1
                truth = world_from_room[ans["room_id"]].inverse() @ view.world_from_scan
                p = ans["pose"]
                err_m, err_rad = Pose2(p["x"], p["y"], p["theta"]).distance_to(truth)
                if err_m > MAX_ERROR_M or err_rad > MAX_ERROR_RAD:
                    wrong.append(Wrong(view.index, ans["room_id"], err_m, err_rad))
            if k % merge_every == 0:
                client.post("/v1/admin/jobs/merge-duplicates").raise_for_status()
            if progress is not None and k % 20 == 0:
                progress(f"{Path(log).name}: {k}/{len(views)} views, {len(wrong)} wrong")
        false_merges = 0
        merges = client.get("/v1/admin/merges").json()
        for m in merges:
            t = m["transform"]
            truth = world_from_room[m["survivor"]].inverse() @ world_from_room[m["absorbed"]]
            err_m, err_rad = Pose2(t["x"], t["y"], t["theta"]).distance_to(truth)
            false_merges += err_m > MAX_ERROR_M or err_rad > MAX_ERROR_RAD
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
    lines += [
        f"  view {w.view} in room {w.room_id}: off by {w.error_m:.2f} m, "
        f"{math.degrees(w.error_rad):.1f} deg"
        for w in r.wrong
    ]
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
