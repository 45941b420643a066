"""Step 4 of a tracked scan: what the tracker's result changes, as one outcome record.

A confirmed recognition merges the scan (and the pending scan it confirms) into its room; a
recognition far out in its room founds a linked room for the robot to go on in; a robot
whose scan nothing explains founds a linked room; an ambiguous scan, or a lost robot's first
recognition, changes no model: it waits as *pending* in the robot's track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from roomrec_core import Candidate, Match, Pose2, RoomModel
from roomrec_core import model as core_model
from roomrec_core import tracking as tr
from roomrec_core.features import project_segments
from roomrec_core.geometry import FloatArray
from service.pipeline.outcomes import Outcomes, came_from
from service.pipeline.scan import ScanInput, match_record, scan_report
from service.settings import Settings
from service.store import (
    MatchRecord,
    ModelUpdate,
    NewRoom,
    PendingScan,
    RobotDeadReckoned,
    RobotFixed,
    ScanOutcome,
    ScanReport,
    SearchContext,
    Store,
    TrackState,
    VersionConflict,
    VersionedModel,
)

NOTHING_WRITTEN = -1  # what :meth:`TrackWrites.apply` returns when no room was written


@dataclass(frozen=True, eq=False)
class Tracked:
    """One tracked scan and what the tracker made of it, as read in one search context."""

    scan: ScanInput
    scan_id: int
    points: FloatArray
    cells: FloatArray
    res: tr.TrackResult
    models: dict[int, VersionedModel]
    ctx: SearchContext
    searched: str
    # what the answer names, kept with the scan (its report)
    candidates: tuple[Candidate, ...] = ()
    discriminating: FloatArray | None = None
    match: Match | None = None  # a recognition's quality, described once (None otherwise)

    @property
    def match_record(self) -> MatchRecord:
        found = match_record(self.match)
        assert found is not None, "a recognized scan carries its described match"
        return found

    @property
    def old_pending(self) -> tuple[int, ...]:
        return tuple(p.scan_id for p in self.ctx.track.pending)

    def report(self) -> ScanReport:
        """The scan's report, its latency up to now."""
        return scan_report(self.scan, self.candidates, self.discriminating)


def describe(model: RoomModel, cells: FloatArray, pose: Pose2, config: tr.TrackingConfig) -> Match:
    """The memo's quality of the scan at ``pose`` in ``model``."""
    return tr.describe(model, cells, pose, radius_m=config.radius_m)


def track_after(t: Tracked, max_pending: int) -> TrackState:
    """The robot's tracker state after the scan: its hypotheses, its pending scans (the
    unconfirmed ones of this scan added, all dropped when the robot was lost), this scan's
    cells and time."""
    res = t.res
    pending: tuple[PendingScan, ...] = ()
    if res.outcome in ("ambiguous", "recognized") and not res.merge_now:
        keep = () if res.lost else t.ctx.track.pending
        new = tuple(PendingScan(t.scan_id, lin, rid, p) for lin, rid, p in res.pending)
        pending = (*keep, *new)[-max_pending:]
    return TrackState(tuple(res.hypotheses), pending, t.cells, t.scan.robot_time)


class TrackWrites:
    """Builds a tracked scan's :class:`ScanOutcome` and has the store apply it."""

    def __init__(self, *, store: Store, outcomes: Outcomes, settings: Settings) -> None:
        self.store = store
        self.outcomes = outcomes
        self.settings = settings
        self.config = settings.tracking_config()

    def apply(self, t: Tracked) -> int | None:
        """Write the outcome: the room written, ``NOTHING_WRITTEN`` when none was, ``None``
        on a version conflict (the caller tracks the scan again)."""
        res = t.res
        if res.outcome == "recognized" and res.merge_now:
            return self._merge(t)
        if res.outcome == "recognized" and res.found:
            return self._found(t)
        if res.outcome == "new_room":
            return self._new_room(t)
        self._unmerged(t)
        return NOTHING_WRITTEN

    def _track(self, t: Tracked) -> TrackState:
        return track_after(t, 4 * self.config.max_hypotheses)

    def _merge(self, t: Tracked) -> int | None:
        """A confirmed recognition: the pending scan it confirms and the scan itself are
        merged into the room."""
        res = t.res
        assert res.room_id is not None and res.pose is not None
        state = t.models[res.room_id]
        now_s = t.scan.taken_at.timestamp()
        applied = self._confirmed_pending(t)
        model = state.model
        for p, feats in [*applied, (None, t.points)]:
            pose = res.pose if p is None else p.pose
            model = core_model.merge_scan(
                model, feats, pose, now_s=now_s, config=self.outcomes.config
            )
        applied_ids = tuple(p.scan_id for p, _ in applied)
        # a lost robot confirmed in a room crossed no edge to get there
        previous = None if res.confirm else came_from(t.ctx.robot_room_id, res.room_id)
        outcome = ScanOutcome(
            t.scan_id,
            t.scan.robot_id,
            "recognized",
            t.searched,
            res.room_id,
            res.pose,
            t.match_record,
            ModelUpdate(res.room_id, state.version, model),
            RobotFixed(came_from=previous),
            track=self._track(t),
            edge=res.new_edge,
            applied=applied_ids,
            discarded=tuple(i for i in t.old_pending if i not in applied_ids),
            report=t.report(),
        )
        try:
            with self.outcomes.locks.hold(res.room_id):
                self.store.record_outcome(outcome)
        except VersionConflict:
            return None
        return res.room_id

    def _found(self, t: Tracked) -> int | None:
        """Recognized far out in its room: stored as the recognition, and a room founded from
        the scan for the robot to go on in."""
        res = t.res
        assert res.room_id is not None and res.pose is not None
        model = RoomModel.from_points(
            t.points, seen_at_s=t.scan.taken_at.timestamp(), viewpoint_xy=t.scan.viewpoint_xy
        )
        return self.store.record_outcome(
            ScanOutcome(
                t.scan_id,
                t.scan.robot_id,
                "recognized",
                t.searched,
                res.room_id,
                res.pose,
                t.match_record,
                NewRoom(model),
                RobotFixed(came_from=came_from(t.ctx.robot_room_id, None)),
                track=self._track(t),
                edge=res.new_edge,
                discarded=t.old_pending,
                report=t.report(),
            )
        )

    def _new_room(self, t: Tracked) -> int | None:
        """Nothing explains the scan: it founds a room (linked by the motion when known)."""
        model = RoomModel.from_points(
            t.points, seen_at_s=t.scan.taken_at.timestamp(), viewpoint_xy=t.scan.viewpoint_xy
        )
        if len(model) < self.settings.min_scan_points:
            track = TrackState((), (), t.cells, t.scan.robot_time)
            self.store.record_outcome(
                ScanOutcome(
                    t.scan_id,
                    t.scan.robot_id,
                    "unrecognized",
                    t.searched,
                    track=track,
                    discarded=t.old_pending,
                    report=t.report(),
                )
            )
            return NOTHING_WRITTEN
        return self.store.record_outcome(
            ScanOutcome(
                t.scan_id,
                t.scan.robot_id,
                "new_room",
                t.searched,
                pose=Pose2(0.0, 0.0, 0.0),
                model=NewRoom(model),
                robot=RobotFixed(came_from=came_from(t.ctx.robot_room_id, None)),
                track=self._track(t),
                edge=t.res.new_edge,
                discarded=t.old_pending,
                report=t.report(),
            )
        )

    def _unmerged(self, t: Tracked) -> None:
        """Ambiguous, or a lost robot's recognition waiting for confirmation: no model
        changes. A recognized robot is placed there (it was lost: it crossed no edge); a stale
        fix dead-reckons."""
        res = t.res
        track = self._track(t)
        recognized = res.outcome == "recognized" and res.room_id in t.models
        robot: RobotFixed | RobotDeadReckoned | None = None
        match = None
        if recognized:
            assert res.room_id is not None and res.pose is not None
            robot = RobotFixed(came_from=None)
            match = t.match_record
        if res.dead_reckoned is not None:
            room, at = res.dead_reckoned
            robot = RobotDeadReckoned(room, at, t.ctx.robot_travel_m + _travel(t.scan))
        kept = {p.scan_id for p in track.pending}
        self.store.record_outcome(
            ScanOutcome(
                t.scan_id,
                t.scan.robot_id,
                res.outcome,
                t.searched,
                room_id=res.room_id if recognized else None,
                pose=res.pose if recognized else None,
                match=match,
                robot=robot,
                track=track,
                merge_state="pending" if t.scan_id in kept else None,
                discarded=tuple(i for i in t.old_pending if i not in kept),
                report=t.report(),
            )
        )

    def _confirmed_pending(self, t: Tracked) -> list[tuple[PendingScan, FloatArray]]:
        """The pending scan a confirmation applies: the latest of the confirmed hypothesis's
        line (earlier ones are discarded: only the last is checked by this scan's motion)."""
        res = t.res
        if res.confirm is None:
            return []
        mine = [p for p in t.ctx.track.pending if p.lineage == res.confirm.lineage]
        if not mine or mine[-1].room_id != res.room_id:
            return []
        latest = mine[-1]
        feats = self.store.scan_features([latest.scan_id]).get(latest.scan_id)
        if feats is None:
            return []
        kind, arr = feats
        return [(latest, project_segments(arr) if kind == "segments" else arr)]


def _travel(scan: ScanInput) -> float:
    """Distance the scan's odometry reports, m (0 without odometry)."""
    return 0.0 if scan.odometry is None else math.hypot(scan.odometry.x, scan.odometry.y)
