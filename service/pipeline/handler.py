"""The scan pipeline: store the scan, recognize it, decide what changes in the world model.

One scan goes through these steps:

1. store it as uploaded (committed: nothing acknowledged is lost);
2. pick the rooms to search (hint, the robot's last room and its neighbours, or all);
3. recognize it in the worker pool, outside any transaction;
4. decide the outcome (merge into the recognized model, or found a new room; where the
   robot is now; the map edge it crossed) and hand it to the store, which applies it in
   one transaction (a model write is checked against the model's version; on conflict go
   back to step 2).
"""

from __future__ import annotations

import dataclasses
import time

from roomrec_core import (
    CELL_SIZE_M,
    Candidate,
    Decision,
    occupied_cells,
    project_segments,
    world,
)
from roomrec_core.geometry import FloatArray
from roomrec_core.odometry import OdometryPrior, check_with_odometry
from service.metrics import Metrics
from service.pipeline import scan_log
from service.pipeline.locks import RoomLocks, retried
from service.pipeline.outcomes import Outcomes
from service.pipeline.scan import ScanInput, ScanResult, match_record
from service.pipeline.tracking import TrackingLocalizer
from service.settings import Settings
from service.store import (
    Invalid,
    SearchContext,
    Store,
    VersionConflict,
    VersionedModel,
)
from service.workers import Workers

UNRECOGNIZED = Decision(outcome="unrecognized", room_id=None, match=None)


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
        self.locks = RoomLocks()
        self.outcomes = Outcomes(
            store=store, locks=self.locks, config=self.config, min_points=settings.min_scan_points
        )
        self.tracker = TrackingLocalizer(
            store=store, workers=workers, settings=settings, outcomes=self.outcomes
        )

    def ground_points(self, scan: ScanInput) -> FloatArray:
        """The scan's groundplane points (segments go through the memo's filter)."""
        if scan.feature_kind == "segments":
            return project_segments(scan.features)
        return scan.features

    def store_scan(self, scan: ScanInput) -> tuple[int | None, int | None]:
        """Store the scan unless it is a query, checking the room its hint names: the scan's
        id (``None`` for a query) and the active room the hint names (after merges, ``None``
        without one); ``Invalid``, with nothing stored, when that room is unknown."""
        hinted = scan.hint.room_id
        if hinted is None and scan.mode == "extend_room":
            raise Invalid(
                'extend_room needs hint {"room_id": <the room the robot is in>}; '
                "use mode localize when the robot does not know its room"
            )
        if scan.mode == "query":
            return None, (None if hinted is None else self.store.resolve_room_id(hinted))
        if scan.stored_id is not None:  # recovery: stored before a restart, processed now
            return scan.stored_id, (None if hinted is None else self.store.resolve_room_id(hinted))
        return self.store.receive_scan(scan.new_scan())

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
                assert scan_id is not None
                previous = self.store.robot_room_id(scan.robot_id)
                result = self.outcomes.new_room(scan, scan_id, points, None, previous)
            elif scan.mode == "extend_room":
                assert hint_room is not None and scan_id is not None
                result, attempts = self._extend(scan, scan_id, points, hint_room, timings)
            else:
                result, attempts = self._localize(
                    scan, scan_id, points, hint_room, n_cells, timings
                )
        except (Invalid, VersionConflict):
            if scan_id is not None and scan.stored_id is None:  # recovery marks it failed
                self.store.discard_scan(scan_id)
            raise

        total_s = time.perf_counter() - t0
        timings["total_ms"] = total_s * 1000.0
        self.metrics.scans.labels(mode=scan.mode, outcome=result.outcome).inc()
        self.metrics.scan_seconds.observe(total_s)
        scan_log.scan_done(scan, result, len(points), attempts, timings)
        return result

    # ---- the modes -------------------------------------------------------------------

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

        def attempt(n: int) -> ScanResult | None:
            nonlocal lock_room
            with self.locks.hold(lock_room):
                if self.settings.tracking:
                    result, lock_room = self.tracker.once(scan, scan_id, points, hint_room, timings)
                else:
                    result, lock_room = self._localize_once(
                        scan, scan_id, points, hint_room, n_cells, timings, n
                    )
            return result

        return retried(
            attempt,
            times=self.settings.update_retries,
            gave_up=f"the model kept changing during {self.settings.update_retries} attempts; "
            "send the scan again",
        )

    # ROOMREC_TRACKING=false: each scan decided alone (the memo's rule, the odometry check). A
    # documented setting, kept for scans that do not follow one robot's motion and as the
    # baseline of tracking: folding it into tracking means dropping the setting.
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
        """One untracked pass of steps 2-4; ``(None, room)`` when the room changed under us."""
        # 2. Which rooms to search.
        ctx = self.store.search_context(scan.robot_id)
        if scan.hint.kind == "absent":
            hint_room = ctx.robot_room_id

        # 3. Recognize, outside any transaction.
        decision, models, searched, prior = self._decide(
            scan, ctx, hint_room, points, n_cells, timings
        )
        if scan.mode == "query":
            return self.outcomes.answer(None, decision, searched, ctx), None
        if decision.same_place:  # one place in two rooms: the merge job's business
            self.store.add_merge_candidates(decision.same_place)

        # 4. Decide what changes; the store applies it in one transaction.
        assert scan_id is not None
        t = time.perf_counter()
        try:
            if decision.outcome == "recognized":
                assert decision.room_id is not None and decision.match is not None
                state = models[decision.room_id]
                if not self.outcomes.merge_into(
                    scan,
                    scan_id,
                    points,
                    state,
                    decision.match,
                    searched,
                    ctx.robot_room_id,
                    decision.candidates,
                ):
                    self._conflict(scan, state.room_id, state.version, attempt)
                    return None, state.room_id
                return self.outcomes.answer(scan_id, decision, searched, ctx), None
            if decision.outcome == "ambiguous":
                self.outcomes.roomless(scan_id, scan, "ambiguous", searched, prior, decision)
                return self.outcomes.answer(scan_id, decision, searched, ctx), None
            result = self.outcomes.new_room(
                scan, scan_id, points, searched, ctx.robot_room_id, decision.candidates
            )
            return dataclasses.replace(result, candidates=decision.candidates), None
        finally:
            timings["update_ms"] = (time.perf_counter() - t) * 1000.0

    def _decide(
        self,
        scan: ScanInput,
        ctx: SearchContext,
        hint_room: int | None,
        points: FloatArray,
        n_cells: int,
        timings: dict[str, float],
    ) -> tuple[Decision, dict[int, VersionedModel], str, OdometryPrior | None]:
        """Step 3: the decision, the models it was made on, which rooms were searched and
        where the robot's odometry puts it (which may refuse a recognition in its room that
        lands elsewhere)."""
        t = time.perf_counter()
        decision, models, searched = self._recognize(ctx, hint_room, points, n_cells)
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
        return decision, models, searched, prior

    def _recognize(
        self, ctx: SearchContext, hint_room: int | None, points: FloatArray, n_cells: int
    ) -> tuple[Decision, dict[int, VersionedModel], str]:
        """Decide among the hinted rooms; when none fits, among all rooms (if configured)."""
        ids, searched = world.rooms_to_search(
            hint_room_id=hint_room, all_room_ids=ctx.room_ids, edges=ctx.edges
        )
        searches = [(ctx.keys_of(ids), searched)]
        if (
            searched == "hint"
            and self.settings.search_all_when_unrecognized
            and len(ctx.room_ids) > len(ids)
        ):
            searches.append((list(ctx.keys), "all"))
        decision, models = UNRECOGNIZED, {}
        for keys, how in searches:
            searched = how
            models = self.store.models_at(keys)
            if not models or n_cells == 0:
                decision = UNRECOGNIZED
            else:
                t = time.perf_counter()
                # lost mode (every room searched): tell each room from its known look-alikes
                alikes = self.store.known_look_alikes() if how == "all" else None
                decision = self.workers.decide(
                    {rid: vm.model for rid, vm in models.items()},
                    points,
                    self.settings.recognition_config(),
                    alikes,
                    ctx.transforms,
                )
                self.metrics.recognition_seconds.observe(time.perf_counter() - t)
            if decision.outcome != "unrecognized":
                break
        return decision, models, searched

    def _extend(
        self,
        scan: ScanInput,
        scan_id: int,
        points: FloatArray,
        room_id: int,
        timings: dict[str, float],
    ) -> tuple[ScanResult, int]:
        previous = self.store.robot_room_id(scan.robot_id)

        def attempt(n: int) -> ScanResult | None:
            with self.locks.hold(room_id):
                return self._extend_once(scan, scan_id, points, room_id, previous, timings, n)

        return retried(
            attempt,
            times=self.settings.update_retries,
            gave_up=f"room {room_id} kept changing during {self.settings.update_retries} "
            "attempts; send the scan again",
        )

    def _extend_once(
        self,
        scan: ScanInput,
        scan_id: int,
        points: FloatArray,
        room_id: int,
        previous: int | None,
        timings: dict[str, float],
        attempt: int,
    ) -> ScanResult | None:
        """Align to the room and merge; ``None`` when the room changed under us."""
        state = self.store.models_of([room_id]).get(room_id)
        if state is None:
            raise Invalid(f"room {room_id} no longer exists; GET /v1/rooms lists the rooms")
        t = time.perf_counter()
        m = None
        if len(occupied_cells(points)):
            found = self.workers.match(state.model, points, radius_m=self.settings.match_radius_m)
            m = None if found is None else found.at_pose()  # merged at its pose: gated there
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
        fit = (Candidate(room_id, m),)
        if not self.outcomes.merge_into(scan, scan_id, points, state, m, "hint", previous, fit):
            self._conflict(scan, room_id, state.version, attempt)
            return None
        return self.outcomes.annotated(
            ScanResult(scan_id, "recognized", room_id, m.pose, match_record(m), fit, "hint")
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

    def _conflict(self, scan: ScanInput, room_id: int, version: int, attempt: int) -> None:
        """Another writer updated the room first: count it; the caller recognizes again."""
        self.metrics.update_conflicts.inc()
        scan_log.update_conflict(scan, room_id, version, attempt)
