"""Steps 2-4 of a ``localize`` or ``query`` scan with tracking: the robot's hypotheses, moved
by its motion, decide the outcome (``roomrec_core.tracking``); the store applies it.

The robot's state between scans (its hypotheses, its pending scans, its last scan's cells
and time) lives in the database with the robot, so any daemon on the database continues the
track. A scan recognized while the robot is tracked is merged at once; a lost robot's first
recognition waits as *pending* until the next scan confirms it along the motion (then it is
merged) or refutes it (then it is discarded): no model changes on one unconfirmed view.
"""

from __future__ import annotations

import hashlib
import math
import threading
import time
from collections import OrderedDict
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from roomrec_core import Candidate, Decision, Match, Pose2, RoomModel, occupied_cells, world
from roomrec_core import tracking as tr
from roomrec_core.geometry import FloatArray
from roomrec_core.recognize import differences
from service.pipeline.outcomes import Outcomes
from service.pipeline.scan import ScanInput, ScanResult, match_record
from service.pipeline.track_writes import NOTHING_WRITTEN, Tracked, TrackWrites, describe
from service.settings import Settings
from service.store import (
    SearchContext,
    Store,
    VersionedModel,
)
from service.workers import Workers

UNRECOGNIZED = Decision(outcome="unrecognized", room_id=None, match=None)


class RecentScans:
    """Each robot's last scan as :func:`roomrec_core.tracking.scan_model` built it, kept
    between its scans (the ``size`` robots seen last), so that the next scan's motion is
    matched against it as built. Keyed by the scan's cells: a robot whose last scan another
    daemon processed gets its model built from the cells the database holds."""

    def __init__(self, size: int = 256) -> None:
        self._size = size
        self._items: OrderedDict[str, tuple[bytes, RoomModel]] = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def _key(cells: FloatArray) -> bytes:
        data = np.ascontiguousarray(cells, dtype=np.float64).tobytes()
        return hashlib.blake2b(data, digest_size=16).digest()

    def model(self, robot_id: str, cells: FloatArray) -> RoomModel:
        """The model of the robot's scan with these cells (built when not kept)."""
        with self._lock:
            found = self._items.get(robot_id)
        if found is not None and found[0] == self._key(cells):
            return found[1]
        return tr.scan_model(cells)

    def keep(self, robot_id: str, cells: FloatArray, model: RoomModel) -> None:
        with self._lock:
            self._items[robot_id] = (self._key(cells), model)
            self._items.move_to_end(robot_id)
            while len(self._items) > self._size:
                self._items.popitem(last=False)


class Decided(NamedTuple):
    """What a tracked scan's answer names, worked out once: it is answered and kept with the
    scan (its report). ``match``: the memo's quality of a recognition (``None`` otherwise)."""

    candidates: tuple[Candidate, ...]
    discriminating: FloatArray
    match: Match | None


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
        self.writes = TrackWrites(store=store, outcomes=outcomes, settings=settings)
        self.recent = RecentScans()

    def once(
        self,
        scan: ScanInput,
        scan_id: int | None,
        points: FloatArray,
        hint_room: int | None,
        timings: dict[str, float],
    ) -> tuple[ScanResult | None, int | None]:
        """One pass; ``(None, room)`` when the room changed under us. ``hint_room`` is the
        active room the scan's hint names, after merges (``Pipeline.store_scan``)."""
        ctx = self.store.search_context(scan.robot_id)
        cells = occupied_cells(points)
        t = time.perf_counter()
        hyps, motion = self._start(scan, ctx, cells)
        models = self.store.models_at(ctx.keys_of(_rooms_near(hyps, ctx)))
        stepped, searched = self._step(hyps, motion, points, models, ctx, scan_id, hint_room)
        res = _hinted(stepped, scan, ctx)
        if res.reason in ("tracked", "confirmed", "extend"):
            searched = "hint"  # where the robot's own track put it
        timings["recognize_ms"] = timings.get("recognize_ms", 0.0) + (time.perf_counter() - t) * 1e3
        if scan.mode == "query":  # nothing is stored, the robot's track included
            if res.outcome == "new_room":
                res = tr.TrackResult("unrecognized", None, None, 0.0, res.hypotheses)
            decided = self._decided(res, cells, models)
            return self._answer(None, res, decided, cells, models, searched), None
        assert scan_id is not None
        t = time.perf_counter()
        decided = self._decided(res, cells, models)  # answered, and kept with the scan
        try:
            written = self.writes.apply(
                Tracked(scan, scan_id, points, cells, res, models, ctx, searched, *decided)
            )
        finally:
            timings["update_ms"] = (time.perf_counter() - t) * 1000.0
        if written is None:
            return None, res.room_id
        return self._answer(scan_id, res, decided, cells, models, searched, written), None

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
        previous = self.recent.model(scan.robot_id, track.last_cells)
        here = tr.scan_model(cells)
        self.recent.keep(scan.robot_id, cells, here)
        motion = tr.scan_motion(previous, here, dt_s=dt_s, config=self.config)
        return hyps, motion if motion is not None else tr.bounded_motion(dt_s, self.config)

    def _step(
        self,
        hyps: list[tr.Hypothesis],
        motion: tr.Motion | None,
        points: FloatArray,
        models: dict[int, VersionedModel],
        ctx: SearchContext,
        scan_id: int | None,
        hint_room: int | None,
    ) -> tuple[tr.TrackResult, str]:
        """The tracker's result, and which rooms were searched (``"hint"``: the robot's
        track, or its hinted room and neighbours, sufficed; ``"all"``)."""
        plain = {rid: vm.model for rid, vm in models.items()}
        serial = scan_id if scan_id is not None else int(time.time() * 1000) % 1_000_000_000
        res = self.workers.track(
            hyps, motion, points, plain, ctx.transforms, None, serial, self.config
        )
        if res is not None:
            return res, "hint"
        decision, searched = self._search(hint_room, ctx, points, models)
        if decision.same_place and scan_id is not None:  # one place in two rooms (not for a
            self.store.add_merge_candidates(decision.same_place)  # query: it stores nothing)
        res = self.workers.track(
            hyps, motion, points, plain, ctx.transforms, decision, serial, self.config
        )
        assert res is not None
        return res, searched

    def _search(
        self,
        hint_room: int | None,
        ctx: SearchContext,
        points: FloatArray,
        models: dict[int, VersionedModel],
    ) -> tuple[Decision, str]:
        """``decide`` over the hinted room (resolved through merges) and its neighbours, then
        (when nothing fits there and ``search_all_when_unrecognized``) over every room; over
        every room without a hint. The models read are added to ``models``. Returns the
        decision and which search made it (``"hint"`` or ``"all"``)."""
        searches = [(list(ctx.keys), "all")]
        if hint_room is not None and hint_room in ctx.room_ids:
            ids, _ = world.rooms_to_search(
                hint_room_id=hint_room, all_room_ids=ctx.room_ids, edges=ctx.edges
            )
            searches.insert(0, (ctx.keys_of(ids), "hint"))
            if not self.settings.search_all_when_unrecognized or len(ids) == len(ctx.keys):
                searches = searches[:1]
        decision, searched = UNRECOGNIZED, searches[0][1]
        for keys, how in searches:
            searched = how
            found = self.store.models_at(keys)
            models.update(found)
            if not found or len(occupied_cells(points)) < 3:
                continue
            # lost mode (every room searched): tell each room from its known look-alikes
            alikes = self.store.known_look_alikes() if how == "all" else None
            decision = self.workers.decide(
                {rid: vm.model for rid, vm in found.items()},
                points,
                self.settings.recognition_config(),
                alikes,
                ctx.transforms,
            )
            if decision.outcome != "unrecognized":
                break
        return decision, searched

    # ---- the answer -----------------------------------------------------------------------

    def _decided(
        self, res: tr.TrackResult, cells: FloatArray, models: dict[int, VersionedModel]
    ) -> Decided:
        """The candidates the answer names (none for a new room), when ambiguous the
        discriminating places, when recognized the memo's quality of the fit."""
        none = np.empty((0, 2))
        if res.outcome == "new_room":
            return Decided((), none, None)
        candidates = tuple(
            Candidate(h.room_id, Match(h.pose, h.share, 0, len(cells), math.nan))
            for h in res.candidates
            if h.room_id in models
        )
        if res.outcome == "recognized" and res.room_id in models and res.pose is not None:
            assert res.room_id is not None
            match = describe(models[res.room_id].model, cells, res.pose, self.config)
            return Decided(candidates, none, match)
        if res.outcome in ("unrecognized", "recognized"):
            return Decided(candidates, none, None)
        places = _discriminating(res.candidates, models, cells, self.config.radius_m)
        return Decided(candidates, places, None)

    def _answer(
        self,
        scan_id: int | None,
        res: tr.TrackResult,
        decided: Decided,
        cells: FloatArray,
        models: dict[int, VersionedModel],
        searched: str,
        written: int = NOTHING_WRITTEN,
    ) -> ScanResult:
        candidates, places, match = decided
        if res.outcome == "unrecognized":
            return ScanResult(scan_id, "unrecognized", None, None, None, candidates, searched)
        if res.outcome == "new_room":
            room_id = None if written == NOTHING_WRITTEN else written
            return ScanResult(
                scan_id, "new_room", room_id, Pose2(0.0, 0.0, 0.0), None, (), searched
            )
        if res.outcome == "recognized":
            assert res.room_id is not None and res.pose is not None and match is not None
            return self.outcomes.annotated(
                ScanResult(
                    scan_id,
                    "recognized",
                    res.room_id,
                    res.pose,
                    match_record(match),
                    candidates,
                    searched,
                    pending=not res.merge_now and not res.found,
                    founded_room_id=written if res.found and written != NOTHING_WRITTEN else None,
                )
            )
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


def _rooms_near(hyps: list[tr.Hypothesis], ctx: SearchContext) -> list[int]:
    """The rooms of the hypotheses and the rooms the map links to them."""
    ids = {h.room_id for h in hyps}
    for h in hyps:
        ids.update(nb for nb, _ in tr.neighbours(ctx.transforms, h.room_id))
    return sorted(ids)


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
