"""Step 4 of the pipeline: what a decision changes, handed to the store as one outcome
record, and the answer the robot gets."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from roomrec_core import Candidate, Decision, Match, Pose2, RoomModel, occupied_cells, world
from roomrec_core import model as core_model
from roomrec_core.geometry import FloatArray
from roomrec_core.model import MaintenanceConfig
from roomrec_core.odometry import OdometryPrior
from roomrec_core.tracking import Hypothesis
from service.pipeline.locks import RoomLocks
from service.pipeline.scan import ScanInput, ScanResult, match_record, scan_report
from service.store import (
    AnnotationRecord,
    ModelUpdate,
    NewRoom,
    RobotDeadReckoned,
    RobotFixed,
    ScanOutcome,
    SearchContext,
    Store,
    TrackState,
    VersionConflict,
    VersionedModel,
)


def came_from(previous_room_id: int | None, room_id: int | None) -> int | None:
    """The room the robot left when its scan puts it in ``room_id`` (``None``: a room being
    founded), or ``None`` when it crossed no edge (``roomrec_core.world.transition_edge``)."""
    if previous_room_id is None:
        return None
    if room_id is not None and world.transition_edge(previous_room_id, room_id) is None:
        return None
    return previous_room_id


def fixed_track(room_id: int, pose: Pose2, points: FloatArray, scan: ScanInput) -> TrackState:
    """A robot's tracker state once it is placed for sure: one confirmed hypothesis (room -1:
    the room the outcome founds)."""
    hypothesis = Hypothesis(room_id, pose, 1.0, True, 1.0)
    return TrackState((hypothesis,), (), occupied_cells(points), scan.robot_time)


class Outcomes:
    """Builds each processed scan's :class:`ScanOutcome` and has the store apply it.

    Parameters
    ----------
    store : Store
        Where outcomes are written.
    locks : RoomLocks
        The pipeline's room locks (a model write holds its room's).
    config : MaintenanceConfig
        How a scan is merged into a model.
    min_points : int
        Fewest occupied cells a scan needs to found a room.
    """

    def __init__(
        self, *, store: Store, locks: RoomLocks, config: MaintenanceConfig, min_points: int
    ) -> None:
        self.store = store
        self.locks = locks
        self.config = config
        self.min_points = min_points

    # ---- the writes ----------------------------------------------------------------

    def merge_into(
        self,
        scan: ScanInput,
        scan_id: int,
        points: FloatArray,
        state: VersionedModel,
        m: Match,
        searched: str,
        previous: int | None,
        candidates: Sequence[Candidate] = (),
    ) -> bool:
        """Merge the scan into the room it was recognized in, placed at ``m.pose``, and move
        the robot there (``candidates``: the decision's, kept with the scan); ``False``
        (nothing written) when the room changed since it was read."""
        merged = core_model.merge_scan(
            state.model, points, m.pose, now_s=scan.taken_at.timestamp(), config=self.config
        )
        outcome = ScanOutcome(
            scan_id=scan_id,
            robot_id=scan.robot_id,
            outcome="recognized",
            searched=searched,
            room_id=state.room_id,
            pose=m.pose,
            match=match_record(m),
            model=ModelUpdate(state.room_id, state.version, merged),
            robot=RobotFixed(came_from=came_from(previous, state.room_id)),
            track=fixed_track(state.room_id, m.pose, points, scan),
            report=scan_report(scan, candidates),
        )
        try:
            with self.locks.hold(state.room_id):
                self.store.record_outcome(outcome)
        except VersionConflict:
            return False
        return True

    def new_room(
        self,
        scan: ScanInput,
        scan_id: int,
        points: FloatArray,
        searched: str | None,
        previous: int | None,
        candidates: Sequence[Candidate] = (),
    ) -> ScanResult:
        """Found a room from the scan (its frame becomes the room frame); ``candidates``:
        the decision's that fitted too little, kept with the scan."""
        model = RoomModel.from_points(
            points, seen_at_s=scan.taken_at.timestamp(), viewpoint_xy=scan.viewpoint_xy
        )
        if len(model) < self.min_points:
            self.roomless(scan_id, scan, "unrecognized", searched, candidates=candidates)
            return ScanResult(scan_id, "unrecognized", None, None, None, (), searched)
        pose = Pose2(0.0, 0.0, 0.0)
        outcome = ScanOutcome(
            scan_id=scan_id,
            robot_id=scan.robot_id,
            outcome="new_room",
            searched=searched,
            pose=pose,
            model=NewRoom(model),
            robot=RobotFixed(came_from=came_from(previous, None)),
            track=fixed_track(-1, pose, points, scan),
            report=scan_report(scan, candidates),
        )
        room_id = self.store.record_outcome(outcome)
        return ScanResult(scan_id, "new_room", room_id, pose, None, (), searched)

    def roomless(
        self,
        scan_id: int,
        scan: ScanInput,
        outcome: str,
        searched: str | None,
        dead_reckoned: OdometryPrior | None = None,
        decision: Decision | None = None,
        *,
        candidates: Sequence[Candidate] = (),
    ) -> None:
        """Record an outcome that changes no room; the robot stays, or moves where its
        odometry puts it (``dead_reckoned``). The ``decision``'s candidates and
        discriminating places (or else ``candidates``) are kept with the scan."""
        robot = None
        if dead_reckoned is not None:
            d = dead_reckoned
            robot = RobotDeadReckoned(d.room_id, d.pose, d.travel_m)
        if decision is None:
            report = scan_report(scan, candidates)
        else:
            places = np.asarray(decision.discriminating, dtype=np.float64).reshape(-1, 2)
            report = scan_report(scan, decision.candidates, places)
        self.store.record_outcome(
            ScanOutcome(scan_id, scan.robot_id, outcome, searched, robot=robot, report=report)
        )

    # ---- the answer ------------------------------------------------------------------

    def answer(
        self, scan_id: int | None, decision: Decision, searched: str, ctx: SearchContext
    ) -> ScanResult:
        recognized = decision.outcome == "recognized"
        result = ScanResult(
            scan_id=scan_id,
            outcome=decision.outcome,
            room_id=decision.room_id if recognized else None,
            pose=decision.match.pose if recognized and decision.match else None,
            match=match_record(decision.match) if recognized else None,
            candidates=decision.candidates,
            searched=searched,
            discriminating=(
                np.asarray(decision.discriminating, dtype=np.float64).reshape(-1, 2)
                if decision.outcome == "ambiguous"
                else np.empty((0, 2))
            ),
        )
        # only rooms that had annotations when the search context was read are asked
        if result.room_id in ctx.annotated_room_ids:
            return self.annotated(result)
        return result

    def annotated(self, result: ScanResult) -> ScanResult:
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
