"""The scan pipeline: store the scan, recognize it, update the world model.

One scan goes through these steps:

1. store it as uploaded (committed: nothing acknowledged is lost);
2. pick the rooms to search (hint, the robot's last room and its neighbours, or all);
3. recognize it in the worker pool, outside any transaction;
4. apply the outcome in one transaction: merge into the recognized model (checked
   against the model's version; on conflict go back to step 2), or found a new room;
   move the robot, strengthen the map edge it crossed.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime
from typing import Literal

import numpy as np

from roomrec_core import (
    CELL_SIZE_M,
    Decision,
    Match,
    Pose2,
    RoomModel,
    occupied_cells,
    project_segments,
    world,
)
from roomrec_core import model as core_model
from roomrec_core.geometry import FloatArray
from roomrec_core.odometry import OdometryPrior, check_with_odometry
from service.metrics import Metrics
from service.settings import Settings
from service.store import (
    AnnotationRecord,
    Invalid,
    MatchRecord,
    ModelUpdate,
    SearchContext,
    Store,
    VersionConflict,
    VersionedModel,
)
from service.workers import Workers

log = logging.getLogger("roomrec.scans")

Mode = Literal["localize", "query", "new_room", "extend_room"]
HintKind = Literal["absent", "lost", "room"]


@dataclass(frozen=True, eq=False)
class ScanInput:
    """A validated scan as the robot sent it.

    ``features`` is (N, 2) groundplane points or (N, 6) segments, in the scan frame.
    """

    robot_id: str
    taken_at: datetime
    mode: Mode
    hint_kind: HintKind
    hint_room_id: int | None
    feature_kind: Literal["points", "segments"]
    features: FloatArray
    images: tuple[tuple[str, bytes], ...] = ()
    odometry: Pose2 | None = None  # this scan's frame in the robot's previous scan's frame

    @property
    def hint_text(self) -> str:
        return str(self.hint_room_id) if self.hint_kind == "room" else self.hint_kind


@dataclass(frozen=True)
class CandidateOut:
    room_id: int
    matched_fraction: float
    pose: Pose2


@dataclass(frozen=True, eq=False)
class ScanResult:
    """What the robot is told about its scan. Annotations and ``discriminating`` are in
    the scan frame."""

    scan_id: int | None
    outcome: str
    room_id: int | None
    pose: Pose2 | None
    match: MatchRecord | None
    candidates: tuple[CandidateOut, ...]
    searched: str | None
    annotations: tuple[AnnotationRecord, ...] = ()
    discriminating: FloatArray = field(default_factory=lambda: np.empty((0, 2)))


def match_record(m: Match | None) -> MatchRecord | None:
    if m is None:
        return None
    return MatchRecord(
        matched_fraction=float(m.matched_fraction),
        matched_points=int(m.matched_points),
        data_points=int(m.data_points),
        variance=float(m.variance),
    )


class RoomLocks:
    """One re-entrant lock per room, for the writers of this process.

    A thread holds at most one room's lock: asked for another room while it holds one, it
    goes on without (the version-checked write still guards that room), so two threads
    can never wait for each other's room.
    """

    def __init__(self) -> None:
        self._guard = threading.Lock()
        self._locks: dict[int, threading.RLock] = {}
        self._held = threading.local()

    @contextmanager
    def hold(self, room_id: int | None) -> Iterator[None]:
        """Hold room ``room_id``'s lock (nothing when ``None`` or another room's is held)."""
        held: int | None = getattr(self._held, "room_id", None)
        if room_id is None or (held is not None and held != room_id):
            yield
            return
        with self._guard:
            lock = self._locks.setdefault(room_id, threading.RLock())
        with lock:
            self._held.room_id = room_id
            try:
                yield
            finally:
                self._held.room_id = held


class Pipeline:
    """Handles scans against one store with one configuration."""

    def __init__(
        self, *, store: Store, settings: Settings, workers: Workers, metrics: Metrics
    ) -> None:
        self.store = store
        self.settings = settings
        self.workers = workers
        self.metrics = metrics
        self.config = settings.maintenance_config()
        self._locks = RoomLocks()

    def ground_points(self, scan: ScanInput) -> FloatArray:
        """The scan's groundplane points (segments go through the memo's filter)."""
        if scan.feature_kind == "segments":
            return project_segments(scan.features)
        return scan.features

    def store_scan(self, scan: ScanInput) -> tuple[int | None, int | None]:
        """Store the scan unless it is a query, checking the room its hint names: the scan's
        id (``None`` for a query) and the active room the hint names (after merges, ``None``
        without one); ``Invalid``, with nothing stored, when that room is unknown."""
        hinted = scan.hint_room_id if scan.hint_kind == "room" else None
        if hinted is None and scan.mode == "extend_room":
            raise Invalid(
                'extend_room needs hint {"room_id": <the room the robot is in>}; '
                "use mode localize when the robot does not know its room"
            )
        if scan.mode == "query":
            return None, (None if hinted is None else self.store.resolve_room_id(hinted))
        return self.store.receive_scan(
            hint_room_id=hinted,
            robot_id=scan.robot_id,
            taken_at=scan.taken_at,
            mode=scan.mode,
            hint=scan.hint_text,
            feature_kind=scan.feature_kind,
            features=scan.features,
            images=scan.images,
        )

    def handle(self, scan: ScanInput) -> ScanResult:
        """Process one scan (the steps in the module docstring); raises ``Invalid`` when
        the scan cannot be used (nothing stored then)."""
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        points = self.ground_points(scan)
        n_cells = len(occupied_cells(points))
        if n_cells > self.settings.max_scan_cells:
            raise Invalid(
                f"the scan covers {n_cells} occupied {CELL_SIZE_M} m grid cells, at most "
                f"{self.settings.max_scan_cells} can be recognized; send the features of one "
                "place (a room's scan covers a few hundred cells)"
            )

        # 1. Store the scan before anything else happens to it.
        scan_id, hint_room = self.store_scan(scan)
        timings["store_ms"] = (time.perf_counter() - t0) * 1000.0

        attempts = 0
        try:
            if scan.mode == "new_room":
                result = self._new_room(scan, scan_id, points, searched=None)
            elif scan.mode == "extend_room":
                assert hint_room is not None
                result, attempts = self._extend(scan, scan_id, points, hint_room, timings)
            else:
                result, attempts = self._localize(
                    scan, scan_id, points, hint_room, n_cells, timings
                )
        except (Invalid, VersionConflict):
            if scan_id is not None:
                self.store.discard_scan(scan_id)
            raise

        total_s = time.perf_counter() - t0
        timings["total_ms"] = total_s * 1000.0
        self.metrics.scans.labels(mode=scan.mode, outcome=result.outcome).inc()
        self.metrics.scan_seconds.observe(total_s)
        if log.isEnabledFor(logging.INFO):
            self._log_scan(scan, result, len(points), attempts, timings)
        return result

    def _log_scan(
        self,
        scan: ScanInput,
        result: ScanResult,
        n_points: int,
        attempts: int,
        timings: dict[str, float],
    ) -> None:
        log.info(
            json.dumps(
                {
                    "event": "scan",
                    "scan_id": result.scan_id,
                    "robot_id": scan.robot_id,
                    "mode": scan.mode,
                    "hint": scan.hint_text,
                    "searched": result.searched,
                    "outcome": result.outcome,
                    "room_id": result.room_id,
                    "points": n_points,
                    "candidates": len(result.candidates),
                    "attempts": attempts,
                    **{k: round(v, 2) for k, v in timings.items()},
                },
                sort_keys=True,
            )
        )

    def _annotated(self, result: ScanResult) -> ScanResult:
        """The result with its room's annotations, in the scan frame."""
        if result.room_id is None or result.pose is None:
            return result
        stored = self.store.annotations(result.room_id)
        if not stored:
            return result
        xy = result.pose.inverse().apply([[a.x, a.y] for a in stored])
        annotations = tuple(
            AnnotationRecord(a.id, a.room_id, a.kind, a.label, float(x), float(y))
            for a, (x, y) in zip(stored, xy.tolist(), strict=True)
        )
        return dataclasses.replace(result, annotations=annotations)

    def _conflict(self, scan: ScanInput, room_id: int, version: int, attempt: int) -> None:
        """Another writer updated the room first: count it; the caller recognizes again."""
        self.metrics.update_conflicts.inc()
        log.info(
            json.dumps(
                {
                    "event": "update_conflict",
                    "robot_id": scan.robot_id,
                    "room_id": room_id,
                    "read_version": version,
                    "attempt": attempt,
                },
                sort_keys=True,
            )
        )

    # ---- the modes -------------------------------------------------------------------

    def _now_s(self, scan: ScanInput) -> float:
        return scan.taken_at.timestamp()

    def _new_room(
        self, scan: ScanInput, scan_id: int | None, points: FloatArray, *, searched: str | None
    ) -> ScanResult:
        """Found a room from the scan (its frame becomes the room frame)."""
        assert scan_id is not None
        model = RoomModel.from_points(points, seen_at_s=self._now_s(scan))
        if len(model) < self.settings.min_scan_points:
            self._record_roomless(scan_id, scan, "unrecognized", searched)
            return ScanResult(scan_id, "unrecognized", None, None, None, (), searched)
        pose = Pose2(0.0, 0.0, 0.0)
        room_id = self.store.record_outcome(
            scan_id=scan_id,
            robot_id=scan.robot_id,
            outcome="new_room",
            searched=searched,
            room_id=None,
            pose=pose,
            match=None,
            new_room=model,
            move_robot=True,
        )
        return ScanResult(scan_id, "new_room", room_id, pose, None, (), searched)

    def _recognize(self, models: dict[int, VersionedModel], points: FloatArray) -> Decision:
        t = time.perf_counter()
        decision = self.workers.decide(
            {rid: st.model for rid, st in models.items()},
            points,
            self.settings.recognition_threshold,
        )
        self.metrics.recognition_seconds.observe(time.perf_counter() - t)
        return decision

    def _localize(
        self,
        scan: ScanInput,
        scan_id: int | None,
        points: FloatArray,
        hint_room: int | None,
        n_cells: int,
        timings: dict[str, float],
    ) -> tuple[ScanResult, int]:
        # Each attempt holds the lock of the room it expects to update from its read to its
        # commit, so no other writer in this process slips in between (only other daemons
        # can): first the hinted room (scans of one room queue rather than recognize in
        # parallel and redo all but one), on a retry the room that changed. A query writes
        # nothing and takes no lock.
        lock_room = hint_room if scan.mode != "query" else None
        for attempt in range(1, self.settings.update_retries + 1):
            with self._locks.hold(lock_room):
                result, conflicted = self._localize_once(
                    scan, scan_id, points, hint_room, n_cells, timings, attempt
                )
            if result is not None:
                return result, attempt
            lock_room = conflicted
        raise VersionConflict(
            f"the model kept changing during {self.settings.update_retries} attempts; "
            "send the scan again"
        )

    def _localize_once(
        self,
        scan: ScanInput,
        scan_id: int | None,
        points: FloatArray,
        hint_room: int | None,
        n_cells: int,
        timings: dict[str, float],
        attempt: int,
    ) -> tuple[ScanResult | None, int | None]:
        """One pass of steps 2-4; ``(None, room)`` when the room changed under us."""
        # 2. Which rooms to search.
        ctx = self.store.search_context(scan.robot_id)
        if scan.hint_kind == "absent":
            hint_room = ctx.robot_room_id
        ids, searched = world.rooms_to_search(
            hint_room_id=hint_room, all_room_ids=ctx.room_ids, edges=ctx.edges
        )
        models = self.store.models_at(ctx.keys_of(ids))

        # 3. Recognize, outside any transaction.
        t = time.perf_counter()
        decision = self._decide(models, points, n_cells)
        if (
            decision.outcome == "unrecognized"
            and searched == "hint"
            and self.settings.search_all_when_unrecognized
            and len(ctx.room_ids) > len(ids)
        ):
            models = self.store.models_at(ctx.keys)
            decision = self._decide(models, points, n_cells)
            searched = "all"
        # The robot's odometry may refuse a recognition in its room that lands elsewhere.
        prior = self._odometry_prior(scan, ctx)
        if prior is not None and prior.room_id in models:
            decision = check_with_odometry(
                decision,
                prior,
                models[prior.room_id].model,
                tolerance=self.settings.odometry_tolerance(),
                radius_m=self.settings.match_radius_m,
            )
        timings["recognize_ms"] = (
            timings.get("recognize_ms", 0.0) + (time.perf_counter() - t) * 1000.0
        )
        candidates = tuple(
            CandidateOut(c.room_id, float(c.match.matched_fraction), c.match.pose)
            for c in decision.candidates
        )
        if scan.mode == "query":
            return self._answer(None, decision, candidates, searched, ctx), None

        # 4. Apply the outcome in one transaction.
        assert scan_id is not None
        t = time.perf_counter()
        if decision.outcome == "recognized":
            assert decision.room_id is not None and decision.match is not None
            state = models[decision.room_id]
            merged = core_model.merge_scan(
                state.model,
                points,
                decision.match.pose,
                now_s=self._now_s(scan),
                config=self.config,
            )
            try:
                with self._locks.hold(decision.room_id):
                    self.store.record_outcome(
                        scan_id=scan_id,
                        robot_id=scan.robot_id,
                        outcome="recognized",
                        searched=searched,
                        room_id=decision.room_id,
                        pose=decision.match.pose,
                        match=match_record(decision.match),
                        model_update=ModelUpdate(decision.room_id, state.version, merged),
                        move_robot=True,
                    )
            except VersionConflict:
                self._conflict(scan, decision.room_id, state.version, attempt)
                return None, decision.room_id
            finally:
                timings["update_ms"] = (time.perf_counter() - t) * 1000.0
            return self._answer(scan_id, decision, candidates, searched, ctx), None
        if decision.outcome == "ambiguous":
            self._record_roomless(scan_id, scan, "ambiguous", searched, dead_reckoned=prior)
            timings["update_ms"] = (time.perf_counter() - t) * 1000.0
            return self._answer(scan_id, decision, candidates, searched, ctx), None
        result = self._new_room(scan, scan_id, points, searched=searched)
        timings["update_ms"] = (time.perf_counter() - t) * 1000.0
        return dataclasses.replace(result, candidates=candidates), None

    def _record_roomless(
        self,
        scan_id: int,
        scan: ScanInput,
        outcome: str,
        searched: str | None,
        *,
        dead_reckoned: OdometryPrior | None = None,
    ) -> None:
        """Record an outcome that changes no room; the robot stays, or moves where its
        odometry puts it (``dead_reckoned``)."""
        self.store.record_outcome(
            scan_id=scan_id,
            robot_id=scan.robot_id,
            outcome=outcome,
            searched=searched,
            room_id=None,
            pose=None,
            match=None,
            dead_reckoned=(
                None
                if dead_reckoned is None
                else (dead_reckoned.room_id, dead_reckoned.pose, dead_reckoned.travel_m)
            ),
        )

    @staticmethod
    def _odometry_prior(scan: ScanInput, ctx: SearchContext) -> OdometryPrior | None:
        """Where the scan's odometry puts the robot in its room, if it sent odometry and the
        daemon knows the robot's pose."""
        if scan.odometry is None or ctx.robot_room_id is None or ctx.robot_pose is None:
            return None
        return OdometryPrior.after(
            ctx.robot_room_id, ctx.robot_pose, ctx.robot_travel_m, scan.odometry
        )

    def _decide(
        self, models: dict[int, VersionedModel], points: FloatArray, n_cells: int
    ) -> Decision:
        if not models or n_cells == 0:
            return Decision(outcome="unrecognized", room_id=None, match=None)
        return self._recognize(models, points)

    def _answer(
        self,
        scan_id: int | None,
        decision: Decision,
        candidates: tuple[CandidateOut, ...],
        searched: str,
        ctx: SearchContext,
    ) -> ScanResult:
        recognized = decision.outcome == "recognized"
        result = ScanResult(
            scan_id=scan_id,
            outcome=decision.outcome,
            room_id=decision.room_id if recognized else None,
            pose=decision.match.pose if recognized and decision.match else None,
            match=match_record(decision.match) if recognized else None,
            candidates=candidates,
            searched=searched,
            discriminating=(
                np.asarray(decision.discriminating, dtype=np.float64).reshape(-1, 2)
                if decision.outcome == "ambiguous"
                else np.empty((0, 2))
            ),
        )
        # only rooms that had annotations when the search context was read are asked
        if result.room_id in ctx.annotated_room_ids:
            return self._annotated(result)
        return result

    def _extend_once(
        self,
        scan: ScanInput,
        scan_id: int,
        points: FloatArray,
        room_id: int,
        timings: dict[str, float],
        attempt: int,
    ) -> ScanResult | None:
        """Align to the room and merge; ``None`` when the room changed under us."""
        state = self.store.load_models([room_id]).get(room_id)
        if state is None:
            raise Invalid(f"room {room_id} no longer exists; GET /v1/rooms lists the rooms")
        t = time.perf_counter()
        m = self.workers.match(state.model, points) if len(occupied_cells(points)) else None
        timings["recognize_ms"] = (time.perf_counter() - t) * 1000.0
        self.metrics.recognition_seconds.observe(time.perf_counter() - t)
        if m is None or m.matched_fraction < self.settings.extend_min_fraction:
            share = 0.0 if m is None else m.matched_fraction
            raise Invalid(
                f"the scan cannot be aligned to room {room_id}: {share:.0%} of its cells "
                f"match, at least {self.settings.extend_min_fraction:.0%} are needed; "
                "take the scan where more of the room's features are in view, or send it "
                "with mode new_room"
            )
        merged = core_model.merge_scan(
            state.model, points, m.pose, now_s=self._now_s(scan), config=self.config
        )
        try:
            with self._locks.hold(room_id):
                self.store.record_outcome(
                    scan_id=scan_id,
                    robot_id=scan.robot_id,
                    outcome="recognized",
                    searched="hint",
                    room_id=room_id,
                    pose=m.pose,
                    match=match_record(m),
                    model_update=ModelUpdate(room_id, state.record.version, merged),
                    move_robot=True,
                )
        except VersionConflict:
            self._conflict(scan, room_id, state.record.version, attempt)
            return None
        candidate = CandidateOut(room_id, float(m.matched_fraction), m.pose)
        return self._annotated(
            ScanResult(
                scan_id, "recognized", room_id, m.pose, match_record(m), (candidate,), "hint"
            )
        )

    def _extend(
        self,
        scan: ScanInput,
        scan_id: int | None,
        points: FloatArray,
        room_id: int,
        timings: dict[str, float],
    ) -> tuple[ScanResult, int]:
        assert scan_id is not None
        for attempt in range(1, self.settings.update_retries + 1):
            with self._locks.hold(room_id):
                result = self._extend_once(scan, scan_id, points, room_id, timings, attempt)
            if result is not None:
                return result, attempt
        raise VersionConflict(
            f"room {room_id} kept changing during {self.settings.update_retries} attempts; "
            "send the scan again"
        )
