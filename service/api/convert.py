"""Records of the store and the core -> response models."""

from __future__ import annotations

import math

from roomrec_core import Candidate, Pose2
from roomrec_core.tracking import Hypothesis
from service.api import listings as ls
from service.api import schemas as s
from service.store import (
    AnnotationRecord,
    CandidateRecord,
    EdgeRecord,
    JobRunRecord,
    MatchRecord,
    MergeRecord,
    RobotRecord,
    RoomHistory,
    RoomRecord,
    RoomVersionRecord,
    ScanRecord,
    ScanSummary,
)


def pose(p: Pose2 | None) -> s.Pose | None:
    return None if p is None else s.Pose(x=p.x, y=p.y, theta=p.theta)


def match(m: MatchRecord | None) -> s.MatchOut | None:
    if m is None:
        return None
    return s.MatchOut(
        matched_fraction=m.matched_fraction,
        matched_points=m.matched_points,
        data_points=m.data_points,
        variance=m.variance if math.isfinite(m.variance) else None,
    )


def annotation(a: AnnotationRecord) -> s.AnnotationOut:
    return s.AnnotationOut(id=a.id, kind=a.kind, label=a.label, x=a.x, y=a.y)


def room(r: RoomRecord) -> s.RoomOut:
    return s.RoomOut(
        id=r.id,
        name=r.name,
        n_points=r.n_points,
        version=r.version,
        origin_scan_id=r.origin_scan_id,
        created_at=r.created_at,
        updated_at=r.updated_at,
        merged_into=r.merged_into,
    )


def edge(e: EdgeRecord) -> s.EdgeOut:
    return s.EdgeOut(
        id=e.id,
        a=e.a,
        b=e.b,
        kind=e.kind,
        traversals=e.traversals,
        transform=pose(e.a_from_b),
        sigma_m=e.sigma_m,
        sigma_rad=e.sigma_rad,
        observations=e.observations,
    )


def hypothesis(h: Hypothesis) -> s.HypothesisOut:
    return s.HypothesisOut(
        room_id=h.room_id, pose=pose(h.pose), matched_fraction=h.share, confirmed=h.confirmed
    )


def candidate(c: Candidate) -> s.CandidateOut:
    return s.CandidateOut(
        room_id=c.room_id, matched_fraction=float(c.match.matched_fraction), pose=pose(c.match.pose)
    )


def robot(r: RobotRecord) -> s.RobotOut:
    return s.RobotOut(
        robot_id=r.robot_id,
        room_id=r.room_id,
        pose=pose(r.pose),
        last_scan_id=r.last_scan_id,
        updated_at=r.updated_at,
        hypotheses=[hypothesis(h) for h in r.hypotheses],
        last_taken_at=r.last_taken_at,
    )


def decision_candidate(c: CandidateRecord) -> s.DecisionCandidate:
    return s.DecisionCandidate(
        room_id=c.room_id,
        pose=s.Pose(x=c.pose.x, y=c.pose.y, theta=c.pose.theta),
        matched_fraction=c.matched_fraction,
        variance=c.variance,
    )


def scan_detail(scan: ScanRecord) -> s.ScanDetail:
    feats = scan.features.tolist()
    report = scan.report
    return s.ScanDetail(
        id=scan.id,
        robot_id=scan.robot_id,
        taken_at=scan.taken_at,
        received_at=scan.received_at,
        mode=scan.mode,
        hint=scan.hint.text,
        points=feats if scan.feature_kind == "points" else None,
        segments=feats if scan.feature_kind == "segments" else None,
        outcome=scan.outcome,
        searched=scan.searched,
        room_id=scan.room_id,
        pose=pose(scan.pose),
        match=match(scan.match),
        processed_at=scan.processed_at,
        merge_state=scan.merge_state,
        candidates=None if report is None else [decision_candidate(c) for c in report.candidates],
        discriminating=None if report is None else report.discriminating.tolist(),
        latency_ms=None if report is None else report.latency_ms,
    )


def scan_summary(r: ScanSummary) -> ls.ScanSummary:
    return ls.ScanSummary(
        id=r.id,
        robot_id=r.robot_id,
        taken_at=r.taken_at,
        received_at=r.received_at,
        processed_at=r.processed_at,
        mode=r.mode,
        outcome=r.outcome,
        room_id=r.room_id,
        pose=pose(r.pose),
        matched_fraction=r.matched_fraction,
        variance=_finite(r.variance),
        latency_ms=r.latency_ms,
        n_points=r.n_features,
        merge_state=r.merge_state,
    )


def job_run(r: JobRunRecord) -> ls.JobRunOut:
    return ls.JobRunOut(
        id=r.id,
        job=r.job,
        status=r.status,
        trigger=r.trigger,
        started_at=r.started_at,
        finished_at=r.finished_at,
        duration_s=r.duration_s,
        holder=r.holder,
        detail=r.detail,
    )


def merge(m: MergeRecord) -> s.MergeOut:
    return s.MergeOut(
        survivor=m.survivor,
        absorbed=m.absorbed,
        survivor_origin_scan_id=m.survivor_origin_scan_id,
        absorbed_origin_scan_id=m.absorbed_origin_scan_id,
        transform=s.Pose(x=m.transform.x, y=m.transform.y, theta=m.transform.theta),
        at=m.at,
    )


def room_version(v: RoomVersionRecord) -> ls.RoomVersionOut:
    return ls.RoomVersionOut(
        version=v.version,
        at=v.at,
        cause=v.change.cause,
        n_points=v.n_points,
        total_weight=v.total_weight,
        scan_ids=list(v.change.scan_ids),
        other_room_id=v.change.other_room_id,
        pruned_points=v.change.pruned_points,
    )


def room_history(h: RoomHistory) -> ls.RoomHistoryOut:
    return ls.RoomHistoryOut(
        room_id=h.room_id,
        merged_into=h.merged_into,
        data=[room_version(v) for v in h.versions.items],
        count=h.versions.count,
        next_cursor=h.versions.next_cursor,
        merges=[merge(m) for m in h.merges],
        absorbed_by=None if h.absorbed_by is None else merge(h.absorbed_by),
    )


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else value
