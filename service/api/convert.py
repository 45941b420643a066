"""Records of the store and the core -> response models."""

from __future__ import annotations

import math

from roomrec_core import Candidate, Pose2
from roomrec_core.tracking import Hypothesis
from service.api import schemas as s
from service.store import AnnotationRecord, EdgeRecord, MatchRecord, RoomRecord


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
