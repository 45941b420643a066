"""``roomrec demo``: the daemon at work in one command.

It starts a real daemon (child process, SQLite in a temporary directory or ``--db``) and talks
to it over HTTP only, as robots would:

1. a simulated robot explores three simulated rooms (each becomes a room), comes back to them
   (recognized, pose compared with the simulator's truth) and, lost, asks where it is;
2. the committed real log (``examples/intel-corrected.log.gz``, Intel Research Lab) is cut
   into station views with their corrected poses; the first views build the map (new rooms,
   or merged into the room they are recognized in), the duplicate-merge job runs, later
   views are sent as a lost robot's scans; pose errors are measured against the corrected
   poses.

The truth of a recognition: the room frame is the scan frame of the room's origin scan, so
the true pose of a scan in room ``r`` is ``world_from_origin(r)^-1 @ world_from_scan``.
"""

from __future__ import annotations

import argparse
import math
import signal
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from roomrec_client import ABSENT, ApiError, Client
from roomrec_core import Pose2
from roomrec_core.datasets.carmen import StationView
from roomrec_eval.launch import Daemon, daemon_process
from roomrec_eval.replay import RoomFrames
from roomrec_eval.truth import MAX_ERROR_M, MAX_ERROR_RAD, error_is_wrong, pose_error

DEFAULT_LOG = Path(__file__).resolve().parents[1] / "examples" / "intel-corrected.log.gz"
SIM_VISITS = ("lab", "office", "store", "lab", "office", "store", "office")
# How long the daemon may take to be ready (its kernels loaded or compiled): a minute on an
# idle machine is plenty, a busy shared one can take several.
STARTUP_TIMEOUT_S = 300.0


@dataclass
class PhaseReport:
    """What one phase of the demo sent and what the daemon answered."""

    name: str
    outcomes: Counter[str] = field(default_factory=Counter)
    errors_m: list[float] = field(default_factory=list)
    errors_rad: list[float] = field(default_factory=list)
    wrong: int = 0

    def add(self, outcome: str, error: tuple[float, float] | None = None) -> None:
        self.outcomes[outcome] += 1
        if error is not None:
            self.errors_m.append(error[0])
            self.errors_rad.append(error[1])
            if error_is_wrong(*error):
                self.wrong += 1

    def line(self) -> str:
        counts = ", ".join(f"{n} {k}" for k, n in sorted(self.outcomes.items()))
        text = f"{self.name}: {sum(self.outcomes.values())} scans -> {counts or 'nothing'}"
        if self.errors_m:
            text += (
                f"; pose error median {np.median(self.errors_m):.2f} m / "
                f"{math.degrees(float(np.median(self.errors_rad))):.1f} deg, max "
                f"{max(self.errors_m):.2f} m / {math.degrees(max(self.errors_rad)):.1f} deg"
            )
        text += f"; wrong recognitions: {self.wrong}"
        return text


@dataclass
class DemoReport:
    phases: list[PhaseReport] = field(default_factory=list)
    rooms: int = 0
    edges: int = 0
    merged: int = 0

    @property
    def wrong(self) -> int:
        return sum(p.wrong for p in self.phases)


def say(text: str = "") -> None:
    print(text, flush=True)


def pose_of(answer: dict[str, Any]) -> Pose2:
    p = answer["pose"]
    return Pose2(float(p["x"]), float(p["y"]), float(p["theta"]))


def fmt_pose(p: Pose2) -> str:
    return f"({p.x:+.2f} m, {p.y:+.2f} m, {math.degrees(p.theta):+.1f} deg)"


def post_scan(client: Client, robot_id: str, points: Any, **fields: Any) -> dict[str, Any]:
    """Send a scan (``Client.send_scan``); the answer as a dict."""
    return client.send_scan(robot_id, points=points, **fields).model_dump()


def run_merge_job(client: Client) -> int:
    """Run the duplicate merge now and print what it did; the number of rooms merged."""
    try:
        job = client.run_merge_job()
    except ApiError as exc:
        say(f"   duplicate-merge job failed ({exc.status_code}): {exc.detail[:200]}")
        return 0
    say(f"   duplicate-merge job: {job.merged} merged, {job.compared} compared")
    return job.merged


# ---- 1. simulated rooms ----------------------------------------------------------------


def simulated_part(client: Client, rng: np.random.Generator) -> tuple[PhaseReport, int]:
    """A robot explores three simulated rooms, revisits them, then gets lost in one."""
    from roomrec_core import sim

    rooms = {
        "lab": sim.make_room(rng, width_m=7.5, depth_m=5.5, n_furniture=3, name="lab"),
        "office": sim.make_room(rng, width_m=5.0, depth_m=4.0, shape="L", name="office"),
        "store": sim.make_room(rng, width_m=9.0, depth_m=6.5, n_shelves=4, name="store"),
    }
    report = PhaseReport("simulated robot")
    origin: dict[int, tuple[str, Pose2]] = {}  # daemon room id -> (sim room, room_from_origin)
    say("1. A simulated robot explores three rooms (lab, office, store) and comes back.")
    for name in SIM_VISITS:
        true_pose = sim.random_pose_in(rooms[name], rng)
        pts = sim.scan(rooms[name], true_pose, rng)
        # carried from room to room (the rooms share no frame): lost, it says so
        ans = post_scan(client, "sim-robot", pts, hint=None)
        _visit(ans, name, true_pose, len(pts), origin, report)
    # A room founded twice (a revisit not recognized) is found and merged by the job; the
    # merge's transform is checked against the truth like a pose.
    merged = run_merge_job(client)
    _check_merges(client, origin, report)
    # The robot is switched off and on again somewhere in the office: lost, nothing stored.
    true_pose = sim.random_pose_in(rooms["office"], rng)
    pts = sim.scan(rooms["office"], true_pose, rng)
    ans = post_scan(client, "sim-robot", pts, mode="query", hint=None)
    _lost_in_the_office(ans, true_pose, origin, report)
    return report, merged


def _visit(
    ans: dict[str, Any],
    name: str,
    true_pose: Pose2,
    n_points: int,
    origin: dict[int, tuple[str, Pose2]],
    report: PhaseReport,
) -> None:
    """Note and print the answer to a scan in the simulated room ``name`` at ``true_pose``."""
    outcome, rid = ans["outcome"], ans["room_id"]
    if outcome == "new_room":
        origin[rid] = (name, true_pose)
        report.add(outcome)
        say(f"   in the {name:6s}: new room {rid} ({n_points} features)")
    elif outcome == "recognized" and rid in origin:
        known_name, origin_pose = origin[rid]
        truth = origin_pose.inverse() @ true_pose
        err = pose_error(pose_of(ans), truth)
        if known_name != name:
            err = (math.inf, math.inf)
        report.add(outcome, err)
        verdict = (
            f"WRONG ROOM ({known_name})"
            if known_name != name
            else f"off by {err[0]:.2f} m, {math.degrees(err[1]):.1f} deg"
        )
        say(
            f"   in the {name:6s}: recognized room {rid} at {fmt_pose(pose_of(ans))}, "
            f"truth {fmt_pose(truth)}: {verdict}"
        )
    else:
        report.add(outcome)
        say(f"   in the {name:6s}: {outcome}")


def _check_merges(
    client: Client, origin: dict[int, tuple[str, Pose2]], report: PhaseReport
) -> None:
    """Check every merge of two simulated rooms against the truth, and print it."""
    for m in client.merges().data:
        if m.survivor in origin and m.absorbed in origin:
            (s_name, s_pose), (a_name, a_pose) = origin[m.survivor], origin[m.absorbed]
            t = m.transform
            got = Pose2(float(t.x), float(t.y), float(t.theta))
            same = s_name == a_name
            merge_err = pose_error(got, s_pose.inverse() @ a_pose) if same else (math.inf, 0.0)
            report.add("merge", merge_err)
            verdict = f"off by {merge_err[0]:.2f} m" if same else "WRONG: different rooms"
            say(
                f"   room {m.absorbed} ({a_name}) merged into room {m.survivor} "
                f"({s_name}), transform {fmt_pose(got)}: {verdict}"
            )


def _lost_in_the_office(
    ans: dict[str, Any],
    true_pose: Pose2,
    origin: dict[int, tuple[str, Pose2]],
    report: PhaseReport,
) -> None:
    """Note and print the answer to the lost robot's query from ``true_pose`` in the office."""
    if ans["outcome"] == "recognized" and ans["room_id"] in origin:
        known_name, origin_pose = origin[ans["room_id"]]
        truth = origin_pose.inverse() @ true_pose
        err = pose_error(pose_of(ans), truth) if known_name == "office" else (math.inf, math.inf)
        report.add("lost query recognized", err)
        say(
            f"   lost in the office (query, every room searched): room {ans['room_id']} "
            f"({known_name}) at {fmt_pose(pose_of(ans))}, truth {fmt_pose(truth)}"
        )
    else:
        report.add(f"lost query {ans['outcome']}")
        say(f"   lost in the office (query, every room searched): {ans['outcome']}")


# ---- 2. a real building ----------------------------------------------------------------


def log_part(
    client: Client, log_path: Path, *, explore_views: int, lost_views: int
) -> tuple[PhaseReport, PhaseReport, int]:
    """Build the map from the log's first views, merge duplicates, localize later views."""
    from roomrec_core.datasets import load_station_views

    say()
    say(f"2. A real building: {log_path.name} (Intel Research Lab, corrected poses).")
    t0 = time.perf_counter()
    views = load_station_views(log_path)
    say(
        f"   {len(views)} station views (every 2 m of travel) read in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    explore = views[:explore_views]
    later = views[explore_views : explore_views + lost_views]
    frames = RoomFrames()

    def truth_error(ans: dict[str, Any], view: StationView) -> tuple[float, float] | None:
        if ans["outcome"] == "recognized" and ans["room_id"] not in frames.world_from_room:
            return (math.inf, math.inf)  # one of the simulated rooms: surely the wrong place
        checked = frames.check(ans, view)  # notes a new room's frame too
        return None if checked is None else (checked.error_m, checked.error_rad)

    def feed(phase: PhaseReport, batch: list[Any], hint: Any) -> None:
        t = time.perf_counter()
        for k, view in enumerate(batch, start=1):
            ans = post_scan(client, "intel-robot", view.points_xy, hint=hint)
            phase.add(ans["outcome"], truth_error(ans, view))
            if k % 10 == 0 or k == len(batch):
                counts = ", ".join(f"{n} {o}" for o, n in sorted(phase.outcomes.items()))
                say(f"   ... {k}/{len(batch)} views ({time.perf_counter() - t:.1f} s): {counts}")

    building = PhaseReport("real log, exploring")
    say(f"   exploring: views 0-{len(explore) - 1}, the robot tracked (hint absent)")
    feed(building, explore, ABSENT)
    merged = run_merge_job(client)
    lost = PhaseReport("real log, lost robot")
    if later:
        say(
            f"   lost robot: views {explore_views}-{explore_views + len(later) - 1} "
            "sent with hint null (every room searched)"
        )
        feed(lost, later, None)
    return building, lost, merged


# ---- the command -----------------------------------------------------------------------


def run_demo(
    *,
    db_path: Path,
    log_path: Path,
    explore_views: int,
    lost_views: int,
    seed: int,
    keep_running: bool,
    port: int | None = None,
) -> DemoReport:
    """Run the demo against a fresh daemon on ``db_path``; prints as it goes."""
    report = DemoReport()
    work = db_path.parent
    env = {"ROOMREC_MERGE_INTERVAL_S": "0", "ROOMREC_DECAY_INTERVAL_S": "0"}
    env["ROOMREC_LOG_LEVEL"] = "warning"
    say(f"Starting the daemon on {db_path} ...")
    with daemon_process(
        db_path=db_path,
        log_path=work / "daemon.log",
        port=port,
        settings_env=env,
        startup_timeout_s=STARTUP_TIMEOUT_S,
    ) as daemon:
        say(f"daemon up at {daemon.base_url}")
        say()
        with Client(daemon.base_url, timeout_s=120.0) as client:
            simulated, report.merged = simulated_part(client, np.random.default_rng(seed))
            report.phases.append(simulated)
            if explore_views > 0:
                building, lost, merged = log_part(
                    client, log_path, explore_views=explore_views, lost_views=lost_views
                )
                report.phases += [building, lost]
                report.merged += merged
            world = client.map()
            report.rooms, report.edges = len(world.rooms), len(world.edges)
        summarize(report, daemon, keep_running=keep_running)
        if keep_running:
            wait_for_interrupt(daemon)
    return report


def summarize(report: DemoReport, daemon: Daemon, *, keep_running: bool) -> None:
    say()
    say("Summary")
    for phase in report.phases:
        say(f"  {phase.line()}")
    say(
        f"  the map: {report.rooms} rooms, {report.edges} connections, "
        f"{report.merged} duplicate rooms merged"
    )
    say(
        f"  wrong recognitions (wrong room, or pose off by more than {MAX_ERROR_M} m / "
        f"{math.degrees(MAX_ERROR_RAD):.0f} deg): {report.wrong}"
    )
    if keep_running:
        say()
        say(f"Dashboard: {daemon.base_url}/dashboard   map: {daemon.base_url}/v1/map")
        say(f"API docs: {daemon.base_url}/docs   the daemon's log: {daemon.log_path}")
    else:
        say("  run `roomrec demo --keep-running` to browse the result in the dashboard")


def wait_for_interrupt(daemon: Daemon) -> None:
    """Wait until Ctrl-C or SIGTERM (the daemon is then stopped by the caller)."""

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    say("The daemon keeps running; press Ctrl-C to stop it.")
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        daemon.process.wait()
    except KeyboardInterrupt:
        say("stopping")
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(args: argparse.Namespace) -> int:
    """The ``roomrec demo`` command."""
    log_path = Path(args.log).expanduser()
    if args.explore_views > 0 and not log_path.is_file():
        raise SystemExit(f"no log at {log_path}; pass --log PATH or --explore-views 0")
    if args.db:
        db_path = Path(args.db).expanduser().resolve()
        if db_path.exists():
            raise SystemExit(f"{db_path} exists; the demo needs a fresh database file")
        db_path.parent.mkdir(parents=True, exist_ok=True)
        report = _run(args, db_path, log_path)
    else:
        with tempfile.TemporaryDirectory(prefix="roomrec-demo-") as tmp:
            report = _run(args, Path(tmp) / "roomrec.db", log_path)
    return 0 if report.wrong == 0 else 1


def _run(args: argparse.Namespace, db_path: Path, log_path: Path) -> DemoReport:
    return run_demo(
        db_path=db_path,
        log_path=log_path,
        explore_views=args.explore_views,
        lost_views=args.lost_views,
        seed=args.seed,
        keep_running=args.keep_running,
        port=args.port,
    )


def add_parser(sub: Any) -> None:
    """Register ``roomrec demo`` on the sub-command parsers ``sub``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "demo",
        help="see the system work in one command",
        description="Start a daemon on a fresh SQLite file, feed it simulated rooms and a real "
        "log through the HTTP API, and print what it recognized.",
    )
    p.add_argument("--db", default=None, help="SQLite file to create (default: a temp dir)")
    p.add_argument("--log", default=str(DEFAULT_LOG), help="Carmen log with corrected poses")
    p.add_argument(
        "--explore-views", type=int, default=50, help="log views that build the map (0: no log)"
    )
    p.add_argument(
        "--lost-views", type=int, default=16, help="later log views sent as a lost robot's"
    )
    p.add_argument("--seed", type=int, default=1989, help="seed of the simulated rooms")
    p.add_argument("--port", type=int, default=None, help="port (default: a free one)")
    p.add_argument(
        "--keep-running",
        action="store_true",
        help="leave the daemon up afterwards and print the dashboard URL",
    )
    p.set_defaults(func=run)
