"""Steps 2-4 of a ``localize`` or ``query`` scan with tracking: the robot's hypotheses, moved
by its motion, decide the outcome (``roomrec_core.tracking``); the store applies it.

The robot's state between scans (its hypotheses, its pending scans, its last scan's cells
and time) lives in the database with the robot, so any daemon on the database continues the
track. A scan recognized while the robot is tracked is merged at once; a lost robot's first
recognition waits as *pending* until the next scan confirms it along the motion (then it is
merged) or refutes it (then it is discarded): no model changes on one unconfirmed view.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from roomrec_core import Candidate, Decision, Match, Pose2, RoomModel, occupied_cells
from roomrec_core import model as core_model
from roomrec_core import tracking as tr
from roomrec_core.features import project_segments
from roomrec_core.geometry import FloatArray
from roomrec_core.recognize import differences
from service.pipeline.outcomes import Outcomes, came_from
from service.pipeline.scan import ScanInput, ScanResult, match_record
from service.settings import Settings
from service.store import (
    ModelUpdate,
    NewRoom,
    PendingScan,
    RobotDeadReckoned,
    RobotFixed,
    ScanOutcome,
    SearchContext,
    Store,
    TrackState,
    VersionConflict,
    VersionedModel,
)
from service.workers import Workers

UNRECOGNIZED = Decision(outcome="unrecognized", room_id=None, match=None)


class TrackingLocalizer:
    """One attempt at a tracked scan: read, track, write (the caller retries on conflict)."""

    def __init__(
        self, *, store: Store, workers: Workers, settings: Settings, outcomes: Outcomes
    ) -> None:
        self.store = store
        self.workers = workers
        self.settings = settings
        self.outcomes = outcomes
        self.config = settings.tracking_config()

    def once(
        self,
        scan: ScanInput,
        scan_id: int | None,
        points: FloatArray,
        timings: dict[str, float],
    ) -> tuple[ScanResult | None, int | None]:
        """One pass; ``(None, room)`` when the room changed under us."""
        ctx = self.store.search_context(scan.robot_id)
        cells = occupied_cells(points)
        t = time.perf_counter()
        hyps, motion = self._start(scan, ctx, cells)
        models = self.store.models_at(ctx.keys_of(_rooms_near(hyps, ctx)))
        res = _hinted(self._step(hyps, motion, points, models, ctx, scan, scan_id), scan, ctx)
        searched = "hint" if res.reason in ("tracked", "confirmed", "extend") else "all"
        timings["recognize_ms"] = timings.get("recognize_ms", 0.0) + (time.perf_counter() - t) * 1e3
        if scan.mode == "query":  # nothing is stored, the robot's track included
            if res.outcome == "new_room":
                res = tr.TrackResult("unrecognized", None, None, 0.0, res.hypotheses)
            return self._answer(None, res, cells, models, searched), None
        assert scan_id is not None
        t = time.perf_counter()
        try:
            written = self._write(scan, scan_id, points, cells, res, models, ctx, searched)
        finally:
            timings["update_ms"] = (time.perf_counter() - t) * 1000.0
        if written is None:
            return None, res.room_id
        return self._answer(scan_id, res, cells, models, searched, written), None

    # ---- reading and tracking ------------------------------------------------------------

    def _start(
        self, scan: ScanInput, ctx: SearchContext, cells: FloatArray
    ) -> tuple[list[tr.Hypothesis], tr.Motion | None]:
        """The hypotheses to carry on and the motion since the robot's last scan. A hint
        (``null``: lost, or a room) starts afresh; so does a robot with no motion to tell."""
        if scan.hint.kind != "absent":
            return [], None
        active = set(ctx.room_ids)
        hyps = [h for h in ctx.track.hypotheses if h.room_id in active]
        track = ctx.track
        dt_s = None
        if track.last_taken_at is not None and scan.robot_time is not None:
            dt_s = (scan.robot_time - track.last_taken_at).total_seconds()
        if scan.odometry is not None:
            return hyps, tr.odometry_motion(scan.odometry, self.config)
        if track.last_cells is None or not hyps:
            return hyps, None
        motion = tr.scan_motion(track.last_cells, cells, dt_s=dt_s, config=self.config)
        return hyps, motion if motion is not None else tr.bounded_motion(dt_s, self.config)

    def _step(
        self,
        hyps: list[tr.Hypothesis],
        motion: tr.Motion | None,
        points: FloatArray,
        models: dict[int, VersionedModel],
        ctx: SearchContext,
        scan: ScanInput,
        scan_id: int | None,
    ) -> tr.TrackResult:
        plain = {rid: vm.model for rid, vm in models.items()}
        serial = scan_id if scan_id is not None else int(time.time() * 1000) % 1_000_000_000
        res = self.workers.track(
            hyps, motion, points, plain, ctx.transforms, None, serial, self.config
        )
        if res is not None:
            return res
        every = self.store.models_at(self._search_keys(scan, ctx))
        models.update(every)
        decision = UNRECOGNIZED
        if every and len(occupied_cells(points)) >= 3:
            decision = self.workers.decide(
                {rid: vm.model for rid, vm in every.items()},
                points,
                self.settings.recognition_config(),
            )
        res = self.workers.track(
            hyps, motion, points, plain, ctx.transforms, decision, serial, self.config
        )
        assert res is not None
        return res

    def _search_keys(self, scan: ScanInput, ctx: SearchContext) -> list:
        """Every room, or the hinted room and its neighbours."""
        if scan.hint.kind == "room" and scan.hint.room_id in ctx.room_ids:
            from roomrec_core import world

            ids, _ = world.rooms_to_search(
                hint_room_id=scan.hint.room_id, all_room_ids=ctx.room_ids, edges=ctx.edges
            )
            return ctx.keys_of(ids)
        return list(ctx.keys)

    # ---- writing ----------------------------------------------------------------------

    def _track(
        self,
        res: tr.TrackResult,
        ctx: SearchContext,
        cells: FloatArray,
        scan: ScanInput,
        scan_id: int | None,
    ) -> TrackState:
        """The robot's tracker state after this scan."""
        pending: tuple[PendingScan, ...] = ()
        if res.outcome in ("ambiguous", "recognized") and not res.merge_now:
            keep = () if res.lost else ctx.track.pending
            new: tuple[PendingScan, ...] = ()
            if scan_id is not None:
                new = tuple(PendingScan(scan_id, lin, rid, p) for lin, rid, p in res.pending)
            pending = (*keep, *new)[-4 * self.config.max_hypotheses :]
        return TrackState(tuple(res.hypotheses), pending, cells, scan.robot_time)

    def _write(
        self,
        scan: ScanInput,
        scan_id: int,
        points: FloatArray,
        cells: FloatArray,
        res: tr.TrackResult,
        models: dict[int, VersionedModel],
        ctx: SearchContext,
        searched: str,
    ) -> int | None | bool:
        """Hand the outcome to the store; the room written (``None`` on a version conflict;
        ``True`` when no room was written)."""
        track = self._track(res, ctx, cells, scan, scan_id)
        old = tuple(p.scan_id for p in ctx.track.pending)
        now_s = scan.taken_at.timestamp()
        if res.outcome == "recognized" and res.merge_now:
            assert res.room_id is not None and res.pose is not None
            state = models[res.room_id]
            applied = self._confirmed_pending(res, ctx)
            model = state.model
            for p, feats in applied:
                model = core_model.merge_scan(
                    model, feats, p.pose, now_s=now_s, config=self.outcomes.config
                )
            model = core_model.merge_scan(
                model, points, res.pose, now_s=now_s, config=self.outcomes.config
            )
            applied_ids = tuple(p.scan_id for p, _ in applied)
            outcome = ScanOutcome(
                scan_id,
                scan.robot_id,
                "recognized",
                searched,
                res.room_id,
                res.pose,
                match_record(_match(state.model, cells, res.pose, self.config)),
                ModelUpdate(res.room_id, state.version, model),
                # a lost robot confirmed in a room crossed no edge to get there
                RobotFixed(
                    came_from=None if res.confirm else came_from(ctx.robot_room_id, res.room_id)
                ),
                track=track,
                edge=res.new_edge,
                applied=applied_ids,
                discarded=tuple(i for i in old if i not in applied_ids),
            )
            try:
                with self.outcomes.locks.hold(res.room_id):
                    self.store.record_outcome(outcome)
            except VersionConflict:
                return None
            return res.room_id
        if res.outcome == "recognized" and res.found:
            assert res.room_id is not None and res.pose is not None
            m = _match(models[res.room_id].model, cells, res.pose, self.config)
            return self.store.record_outcome(
                ScanOutcome(
                    scan_id,
                    scan.robot_id,
                    "recognized",
                    searched,
                    res.room_id,
                    res.pose,
                    match_record(m),
                    NewRoom(RoomModel.from_points(points, seen_at_s=now_s)),
                    RobotFixed(came_from=came_from(ctx.robot_room_id, None)),
                    track=track,
                    edge=res.new_edge,
                    discarded=old,
                )
            )
        if res.outcome == "new_room":
            model = RoomModel.from_points(points, seen_at_s=now_s)
            if len(model) < self.settings.min_scan_points:
                self.store.record_outcome(
                    ScanOutcome(
                        scan_id,
                        scan.robot_id,
                        "unrecognized",
                        searched,
                        track=TrackState((), (), cells, scan.robot_time),
                        discarded=old,
                    )
                )
                return True
            room_id = self.store.record_outcome(
                ScanOutcome(
                    scan_id,
                    scan.robot_id,
                    "new_room",
                    searched,
                    pose=Pose2(0.0, 0.0, 0.0),
                    model=NewRoom(model),
                    robot=RobotFixed(came_from=came_from(ctx.robot_room_id, None)),
                    track=track,
                    edge=res.new_edge,
                    discarded=old,
                )
            )
            return room_id
        # ambiguous, or recognized with its merge pending (the robot is placed there; it was
        # lost, so it crossed no edge to get there)
        pending = track.pending
        robot: RobotFixed | RobotDeadReckoned | None = None
        if recognized_now := res.outcome == "recognized":
            robot = RobotFixed(came_from=None)
        if res.dead_reckoned is not None:
            room, at = res.dead_reckoned
            robot = RobotDeadReckoned(room, at, ctx.robot_travel_m + _travel(scan))
        kept = {p.scan_id for p in pending}
        recognized = recognized_now
        self.store.record_outcome(
            ScanOutcome(
                scan_id,
                scan.robot_id,
                res.outcome,
                searched,
                room_id=res.room_id if recognized else None,
                pose=res.pose if recognized else None,
                match=(
                    match_record(_match(models[res.room_id].model, cells, res.pose, self.config))
                    if recognized and res.room_id in models and res.pose is not None
                    else None
                ),
                robot=robot,
                track=track,
                merge_state="pending" if any(p.scan_id == scan_id for p in pending) else None,
                discarded=tuple(i for i in old if i not in kept),
            )
        )
        return True

    def _confirmed_pending(
        self, res: tr.TrackResult, ctx: SearchContext
    ) -> list[tuple[PendingScan, FloatArray]]:
        """The pending scan a confirmation applies: the latest of the confirmed hypothesis's
        line (earlier ones are discarded: only the last is checked by this scan's motion)."""
        if res.confirm is None:
            return []
        mine = [p for p in ctx.track.pending if p.lineage == res.confirm.lineage]
        if not mine or mine[-1].room_id != res.room_id:
            return []
        latest = mine[-1]
        feats = self.store.scan_features([latest.scan_id]).get(latest.scan_id)
        if feats is None:
            return []
        kind, arr = feats
        return [(latest, project_segments(arr) if kind == "segments" else arr)]

    # ---- the answer -----------------------------------------------------------------------

    def _answer(
        self,
        scan_id: int | None,
        res: tr.TrackResult,
        cells: FloatArray,
        models: dict[int, VersionedModel],
        searched: str,
        written: int | None | bool = True,
    ) -> ScanResult:
        candidates = tuple(
            Candidate(h.room_id, Match(h.pose, h.share, 0, len(cells), math.nan))
            for h in res.candidates
            if h.room_id in models
        )
        if res.outcome == "unrecognized":
            return ScanResult(scan_id, "unrecognized", None, None, None, candidates, searched)
        if res.outcome == "new_room":
            room_id = written if isinstance(written, int) and written is not True else None
            return ScanResult(
                scan_id, "new_room", room_id, Pose2(0.0, 0.0, 0.0), None, (), searched
            )
        if res.outcome == "recognized":
            assert res.room_id is not None and res.pose is not None
            m = _match(models[res.room_id].model, cells, res.pose, self.config)
            return self.outcomes.annotated(
                ScanResult(
                    scan_id,
                    "recognized",
                    res.room_id,
                    res.pose,
                    match_record(m),
                    candidates,
                    searched,
                    pending=not res.merge_now and not res.found,
                )
            )
        places = _discriminating(res.candidates, models, cells, self.config.radius_m)
        return ScanResult(
            scan_id, res.outcome, None, None, None, candidates, searched, discriminating=places
        )


def _hinted(res: tr.TrackResult, scan: ScanInput, ctx: SearchContext) -> tr.TrackResult:
    """A robot that names its room confirms a recognition there: it is merged at once."""
    if scan.hint.kind != "room" or res.outcome != "recognized" or res.merge_now or res.found:
        return res
    if res.room_id is None or res.pose is None:
        return res
    h = replace(res.hypotheses[0], confirmed=True) if res.hypotheses else None
    if h is None or h.room_id != res.room_id:
        return res
    return replace(res, hypotheses=(h,), merge_now=True, pending=(), candidates=(h,))


def _travel(scan: ScanInput) -> float:
    """Distance the scan's odometry reports, m (0 without odometry)."""
    return 0.0 if scan.odometry is None else math.hypot(scan.odometry.x, scan.odometry.y)


def _rooms_near(hyps: list[tr.Hypothesis], ctx: SearchContext) -> list[int]:
    """The rooms of the hypotheses and the rooms the map links to them."""
    ids = {h.room_id for h in hyps}
    for h in hyps:
        ids.update(nb for nb, _ in tr.neighbours(ctx.transforms, h.room_id))
    return sorted(ids)


def _match(model: RoomModel, cells: FloatArray, pose: Pose2, config: tr.TrackingConfig) -> Match:
    """The memo's quality of the scan at ``pose`` in ``model``."""
    return tr.describe(model, cells, pose, radius_m=config.radius_m)


def _discriminating(
    hyps: tuple[tr.Hypothesis, ...],
    models: dict[int, VersionedModel],
    cells: FloatArray,
    radius_m: float,
) -> FloatArray:
    """Where (scan frame) the two best hypotheses predict different features: distinct
    cells, nearest to the robot first."""
    usable = [h for h in hyps if h.room_id in models]
    if len(usable) < 2:
        return np.empty((0, 2))
    a, b = usable[0], usable[1]
    mine = a.pose.inverse().apply(models[a.room_id].model.points_xy)
    theirs = b.pose.inverse().apply(models[b.room_id].model.points_xy)
    places = occupied_cells(differences(mine, theirs, radius_m))
    order = np.argsort(np.hypot(places[:, 0], places[:, 1]), kind="stable")
    return places[order]
