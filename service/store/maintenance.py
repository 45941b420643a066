"""Maintenance: merges of duplicate rooms, maintained models, job runs, health and statistics
(the jobs' leases: ``leases``)."""

from __future__ import annotations

import json
from dataclasses import replace
from datetime import datetime
from typing import Any

from sqlalchemy import delete, func, or_, select, text, update
from sqlalchemy.orm import Session

from roomrec_core import Pose2, RoomModel
from service.store import cursors
from service.store import tables as t
from service.store.base import StoreBase
from service.store.codecs import (
    decode_track,
    encode_track,
    model_columns,
    pose,
    pose_columns,
    version_row,
)
from service.store.errors import VersionConflict
from service.store.pages import (
    JobRunRecord,
    Page,
)
from service.store.records import (
    MergeRecord,
    ModelChange,
    ModelUpdate,
    TrackState,
    VersionedModel,
)

JOBS = ("merge-duplicates", "decay")
JOB_RUNS = "job runs"


class MaintenanceStore(StoreBase):
    """What the background jobs and the admin endpoints read and write."""

    # ---- merges and maintained models ------------------------------------------------

    def merges(self) -> list[MergeRecord]:
        with self.reading() as s:
            rows = s.scalars(select(t.Merge).order_by(t.Merge.id)).all()
            return [
                MergeRecord(
                    survivor=r.survivor_id,
                    absorbed=r.absorbed_id,
                    survivor_origin_scan_id=r.survivor_origin_scan_id,
                    absorbed_origin_scan_id=r.absorbed_origin_scan_id,
                    transform=Pose2(r.tx, r.ty, r.ttheta),
                    at=r.at,
                )
                for r in rows
            ]

    def replace_model(self, update_: ModelUpdate) -> None:
        """Write a maintained model (decay, pruning), recorded in the room's history with the
        points it lost; ``VersionConflict`` when it changed."""
        with self._writing_core() as conn:
            before = conn.scalar(select(t.Room.n_points).where(t.Room.id == update_.room_id))
            pruned = max(0, (before or 0) - len(update_.model))
            decayed = ModelChange("decay", pruned_points=pruned)
            key = self._sql.write_model_at(conn, update_, now=self.clock(), change=decayed)
        self.models.put(key, update_.model)

    def apply_merge(
        self,
        *,
        survivor: VersionedModel,
        absorbed: VersionedModel,
        survivor_from_absorbed: Pose2,
        merged: RoomModel,
    ) -> None:
        """Absorb one room into another in one transaction.

        The survivor gets the merged model; the absorbed room keeps its rows with
        ``merged_into`` set; scans, robots, annotations and edges move to the survivor
        with their coordinates brought into the survivor's frame; the merge is recorded.
        Raises ``VersionConflict`` when either room changed since it was read.
        """
        sid, aid, tf = survivor.room_id, absorbed.room_id, survivor_from_absorbed
        now = self.clock()
        with self.writing() as s:
            for state, values in (
                (survivor, model_columns(merged)),
                (absorbed, {"merged_into": sid}),
            ):
                _write_versioned(s, state, values, now)
            for room, model, change in (
                (survivor, merged, ModelChange("merge", other_room_id=aid)),
                (absorbed, absorbed.model, ModelChange("merged_into", other_room_id=sid)),
            ):
                row = version_row(room.room_id, room.version + 1, model, now, change)
                s.add(t.RoomVersion(**row))
            s.execute(
                update(t.Room)
                .where(t.Room.merged_into == aid)
                .values(merged_into=sid)
                .execution_options(synchronize_session=False)
            )
            _move_into(s, aid, sid, tf, now)
            for pairs in (t.LookAlike, t.MergeCandidate):  # the next pass finds them again
                s.execute(
                    delete(pairs).where(or_(pairs.room_id == aid, pairs.other_room_id == aid))
                )
            _move_tracks(s, aid, sid, tf)
            _rekey_edges(s, aid, sid, tf, now)
            s.add(
                t.Merge(
                    survivor_id=sid,
                    absorbed_id=aid,
                    survivor_origin_scan_id=survivor.key.origin_scan_id,
                    absorbed_origin_scan_id=absorbed.key.origin_scan_id,
                    tx=tf.x,
                    ty=tf.y,
                    ttheta=tf.theta,
                    at=now,
                )
            )

    # ---- job runs ---------------------------------------------------------

    def record_job_run(
        self,
        *,
        job: str,
        holder: str,
        trigger: str,
        status: str,
        detail: dict[str, Any],
        started_at: datetime,
    ) -> None:
        with self.writing() as s:
            s.add(
                t.JobRun(
                    job=job,
                    holder=holder,
                    trigger=trigger,
                    status=status,
                    detail=json.dumps(detail, sort_keys=True, default=str),
                    started_at=started_at,
                    finished_at=self.clock(),
                )
            )

    def list_job_runs(
        self, job: str | None, limit: int, cursor: str | None = None
    ) -> Page[JobRunRecord]:
        """The runs of ``job`` (every job's when ``None``), newest first, ``limit`` of them
        after the cursor; ``Invalid`` for a cursor this list did not give."""
        after = cursors.decode_int(JOB_RUNS, cursor)
        where = [] if job is None else [t.JobRun.job == job]
        page = select(t.JobRun).where(*where)
        if after is not None:
            page = page.where(t.JobRun.id < after)
        with self.reading() as s:
            rows = s.scalars(page.order_by(t.JobRun.id.desc()).limit(limit + 1)).all()
            count = _count(s, t.JobRun, *where)
            items = tuple(_job_run(r) for r in rows[:limit])
        more = len(rows) > limit
        return Page(items, count, cursors.encode(JOB_RUNS, items[-1].id) if more else None)

    # ---- health and statistics -------------------------------------------------------

    def ping(self) -> None:
        """Raise when the database does not answer."""
        with self.reading() as s:
            s.execute(text("SELECT 1"))

    def count_active_rooms(self) -> int:
        with self.reading() as s:
            return _count(s, t.Room, t.Room.merged_into.is_(None))

    def stats(self) -> dict[str, Any]:
        with self.reading() as s:
            rooms = _count(s, t.Room)
            active = _count(s, t.Room, t.Room.merged_into.is_(None))
            points = (
                s.scalar(select(func.sum(t.Room.n_points)).where(t.Room.merged_into.is_(None))) or 0
            )
            outcomes = dict(
                s.execute(select(t.Scan.outcome, func.count()).group_by(t.Scan.outcome)).all()
            )
            return {
                "rooms": active,
                "rooms_merged": rooms - active,
                "model_points": int(points),
                "scans": sum(outcomes.values()),
                "scans_by_outcome": {
                    (k if k is not None else "pending"): v
                    for k, v in sorted(outcomes.items(), key=lambda kv: str(kv[0]))
                },
                "robots": _count(s, t.Robot),
                "edges": _count(s, t.Edge),
                "annotations": _count(s, t.Annotation),
                "merges": _count(s, t.Merge),
                "last_job_runs": _last_job_runs(s),
            }


def _count(s: Session, table: type[t.Base], *where: Any) -> int:
    return s.scalar(select(func.count()).select_from(table).where(*where)) or 0


def _job_run(row: t.JobRun) -> JobRunRecord:
    return JobRunRecord(
        id=row.id,
        job=row.job,
        status=row.status,
        trigger=row.trigger,
        holder=row.holder,
        detail=json.loads(row.detail),
        started_at=row.started_at,
        finished_at=row.finished_at,
    )


def _last_job_runs(s: Session) -> dict[str, Any]:
    last_runs = {}
    for job in JOBS:
        row = s.scalars(
            select(t.JobRun).where(t.JobRun.job == job).order_by(t.JobRun.id.desc())
        ).first()
        if row is not None:
            last_runs[job] = {
                "status": row.status,
                "finished_at": row.finished_at.isoformat(),
                "detail": json.loads(row.detail),
            }
    return last_runs


def _write_versioned(
    s: Session, state: VersionedModel, values: dict[str, Any], now: datetime
) -> None:
    """Update a room read at ``state.version``; ``VersionConflict`` when it changed since."""
    res = s.execute(
        update(t.Room)
        .where(
            t.Room.id == state.room_id,
            t.Room.version == state.version,
            t.Room.merged_into.is_(None),
        )
        .values(version=t.Room.version + 1, updated_at=now, **values)
        .execution_options(synchronize_session=False)
    )
    if res.rowcount != 1:  # type: ignore[attr-defined]
        raise VersionConflict(f"room {state.room_id} changed; retry the merge")


def _move_into(s: Session, aid: int, sid: int, tf: Pose2, now: datetime) -> None:
    """Scans, robots and annotations of room ``aid`` move to ``sid``, into its frame."""
    for scan in s.scalars(select(t.Scan).where(t.Scan.room_id == aid)):
        scan.room_id = sid
        p = pose(scan.pose_x, scan.pose_y, scan.pose_theta)
        if p is not None:
            p = tf.compose(p)
            scan.pose_x, scan.pose_y, scan.pose_theta = p.x, p.y, p.theta
    for robot in s.scalars(select(t.Robot).where(t.Robot.room_id == aid)):
        robot.room_id = sid
        p = pose(robot.pose_x, robot.pose_y, robot.pose_theta)
        if p is not None:
            p = tf.compose(p)
            robot.pose_x, robot.pose_y, robot.pose_theta = p.x, p.y, p.theta
        robot.updated_at = now
    for ann in s.scalars(select(t.Annotation).where(t.Annotation.room_id == aid)):
        x, y = tf.apply([[ann.x, ann.y]])[0]
        ann.room_id, ann.x, ann.y = sid, float(x), float(y)


def _move_tracks(s: Session, aid: int, sid: int, tf: Pose2) -> None:
    """Robots' hypotheses and pending scans in room ``aid`` move to ``sid``, into its frame."""
    for robot in s.scalars(select(t.Robot).where(t.Robot.track.is_not(None))):
        track = decode_track(robot.track, None, None)
        if not any(h.room_id == aid for h in track.hypotheses) and not any(
            p.room_id == aid for p in track.pending
        ):
            continue
        moved = TrackState(
            tuple(
                replace(h, room_id=sid, pose=tf @ h.pose) if h.room_id == aid else h
                for h in track.hypotheses
            ),
            tuple(
                replace(p, room_id=sid, pose=tf @ p.pose) if p.room_id == aid else p
                for p in track.pending
            ),
        )
        robot.track = encode_track(moved)


def _rekey_edges(s: Session, aid: int, sid: int, tf: Pose2, now: datetime) -> None:
    """Edges of room ``aid`` become edges of ``sid`` (their transforms brought into its
    frame, ``tf`` = sid_from_aid): an edge between the two goes away, one that now
    duplicates another adds its traversals to it."""
    for edge in list(s.scalars(select(t.Edge).where(or_(t.Edge.a == aid, t.Edge.b == aid)))):
        a = sid if edge.a == aid else edge.a
        b = sid if edge.b == aid else edge.b
        a_from_b = pose(edge.tx, edge.ty, edge.ttheta)
        if a_from_b is not None:
            a_from_b = tf @ a_from_b if edge.a == aid else a_from_b @ tf.inverse()
        s.delete(edge)
        s.flush()
        if a == b:
            continue
        if a > b:
            a, b = b, a
            a_from_b = None if a_from_b is None else a_from_b.inverse()
        other = s.scalars(
            select(t.Edge).where(t.Edge.a == a, t.Edge.b == b, t.Edge.kind == edge.kind)
        ).first()
        if other is not None:
            other.traversals += edge.traversals
            other.updated_at = now
            if other.tx is None and a_from_b is not None:
                other.tx, other.ty, other.ttheta = a_from_b.x, a_from_b.y, a_from_b.theta
                other.observations = edge.observations
        else:
            s.add(
                t.Edge(
                    a=a,
                    b=b,
                    kind=edge.kind,
                    traversals=edge.traversals,
                    created_at=edge.created_at,
                    updated_at=now,
                    **pose_columns(a_from_b, prefix="t"),
                    sigma_m=edge.sigma_m,
                    sigma_rad=edge.sigma_rad,
                    observations=edge.observations,
                    disagreements=edge.disagreements,
                )
            )
        s.flush()
