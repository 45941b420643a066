"""Look-alike places, known before a robot is lost in them.

A room's *look-alikes* are the other places its model fits that are not the same place:
another room whose points fit it (the opposite arm of a symmetric hall), or the room itself
moved or turned (a room that looks the same turned 180 degrees). They are found as the
duplicate finder finds duplicates, by matching the models
against one another: for every candidate pair (all pairs of a few rooms, else each room with
the rooms the lost-mode index ranks best for its points) every distinct fit of one model's
points into the other whose overlap (matched points over the smaller model's size, as in
:mod:`roomrec_core.duplicates`) reaches ``min_overlap``; and every fit of a model to its own
points away from the identity. ``min_overlap`` is half, not the recognition threshold: a query
sees part of a place, and two views that share only half their points can both fit it above the
threshold (in ACES a query fits a view of the opposite arm at 0.98 and a view of its own place
at 0.93, while the two views as wholes share 0.58). A loose record costs only time: ``decide``
asks a look-alike to fit the query above the recognition threshold before it is a rival.

Whether a fit of two rooms is the same place or only alike: when the map relates the two
rooms (``building_from_room``, the rooms of one connected map in one frame), the fit is the
same place when it agrees with the map (within ``same_pose_m`` / ``same_pose_rad``); for rooms
the map does not relate, when it passes the duplicate finder's test at that transform
(:func:`roomrec_core.same_place.same_place_at`). A fit that is the same place is the merge
job's business, not a look-alike.

``decide(..., look_alikes=...)`` then asks a lost query recognized in a room to tell it from
each of the room's look-alikes (its step 5).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import replace
from functools import partial

import numpy as np

from roomrec_core.duplicates import candidate_pairs
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import occupied_cells
from roomrec_core.model import RoomModel
from roomrec_core.recognize import (
    DEFAULT_RECOGNITION,
    Decision,
    RecognitionConfig,
    cells_hit,
    differences,
    match_hypotheses,
    told_apart,
)
from roomrec_core.same_place import LookAlike, RoomMap, SamePlace, same_place_at
from roomrec_core.tracking import EdgeTransform, neighbours


def find_look_alikes(
    models: Mapping[int, RoomModel],
    *,
    building_from_room: Mapping[int, Pose2] | None = None,
    map_of: Mapping[int, int] | None = None,
    min_overlap: float = 0.5,
    radius_m: float = 0.3,
    same_pose_m: float = 0.5,
    same_pose_rad: float = math.radians(5.0),
    threshold: float = 0.7,
    min_view_agreement: float = 0.8,
    min_points: int = 10,
    candidates_per_room: int = 16,
    all_pairs_up_to: int = 24,
) -> dict[int, tuple[LookAlike, ...]]:
    """Each room's look-alikes (the module notes), best overlap first; only the rooms that
    have some.

    Parameters
    ----------
    models : mapping of int to RoomModel
        Room id -> model, each in its own frame.
    building_from_room, map_of : mapping of int to Pose2, of int to int, optional
        The rooms the map relates, each in the frame of its connected map, and which one
        (:func:`map_frames`; ``map_of`` None: all in one): a fit of two rooms of one map is
        the same place when it agrees with their frames.
    min_overlap, radius_m : float
        Least overlap of a look-alike, in (0, 1]; match radius of a point pair.
    same_pose_m, same_pose_rad : float
        A fit this close to the map's transform (or, for a room and itself, to the identity)
        is the same place.
    threshold, min_view_agreement : float
        The duplicate finder's test for rooms the map does not relate.
    min_points, candidates_per_room, all_pairs_up_to : int
        As in :func:`roomrec_core.duplicates.find_duplicates`.
    """
    if not 0.0 < min_overlap <= 1.0:
        raise ValueError(f"min_overlap must be in (0, 1], got {min_overlap}")
    known = RoomMap(building_from_room or {}, map_of)
    found: dict[int, list[LookAlike]] = {}
    same_place = partial(
        same_place_at, threshold=threshold, min_view_agreement=min_view_agreement, radius_m=radius_m
    )
    tol = (same_pose_m, same_pose_rad)
    pairs = candidate_pairs(models, min_points, candidates_per_room, all_pairs_up_to)
    selves = [(i, i) for i, m in models.items() if len(m) >= min_points]
    for a, b in sorted(pairs) + selves:
        for a_from_b, overlap in _fits(models[a], models[b], min_overlap, radius_m):
            if _same(a, b, a_from_b, known, tol) or (
                (a != b and not known.related(a, b))
                and same_place(models[a], models[b], a_from_b) is not None
            ):
                continue
            _add(found, a, LookAlike(b, a_from_b, overlap), *tol)
            _add(found, b, LookAlike(a, a_from_b.inverse(), overlap), *tol)
    return {
        a: tuple(sorted(kept, key=lambda k: (-k.overlap, k.room_id))) for a, kept in found.items()
    }


def map_frames(edges: Sequence[EdgeTransform]) -> tuple[dict[int, Pose2], dict[int, int]]:
    """Each room the edge transforms link, in the frame of its connected map
    (``building_from_room``; the map's lowest room id is its origin, reached along a
    breadth-first tree of edges), and which map it is in (that lowest id). Linear in the
    edges (lost-mode ``decide`` gets the map on every scan)."""
    touching: dict[int, list[EdgeTransform]] = {}
    for e in edges:
        touching.setdefault(e.a, []).append(e)
        if e.b != e.a:
            touching.setdefault(e.b, []).append(e)
    rooms = sorted(touching)
    frames: dict[int, Pose2] = {}
    map_of: dict[int, int] = {}
    for root in rooms:
        if root in frames:
            continue
        frames[root], map_of[root] = Pose2(0.0, 0.0, 0.0), root
        queue = deque([root])
        while queue:
            r = queue.popleft()
            for nb, nb_from_r in neighbours(touching[r], r):
                if nb not in frames:
                    frames[nb], map_of[nb] = frames[r] @ nb_from_r.inverse(), root
                    queue.append(nb)
    return frames, map_of


def _same(a: int, b: int, a_from_b: Pose2, known: RoomMap, tol: tuple[float, float]) -> bool:
    """Whether the map says the fit is the same place: a room and itself at the identity, or
    two rooms it relates at its transform."""
    if a == b:
        return a_from_b.within(Pose2(0.0, 0.0, 0.0), *tol)
    if known.related(a, b):
        frames = known.building_from_room
        return a_from_b.within(frames[a].inverse() @ frames[b], *tol)
    return False


def _add(
    found: dict[int, list[LookAlike]], a: int, alike: LookAlike, max_m: float, max_rad: float
) -> None:
    """Record ``alike`` for room ``a`` unless it has that room at about that transform."""
    kept = found.setdefault(a, [])
    if not any(
        k.room_id == alike.room_id
        and k.room_from_other.within(alike.room_from_other, max_m, max_rad)
        for k in kept
    ):
        kept.append(alike)


def _fits(
    a: RoomModel, b: RoomModel, min_overlap: float, radius_m: float
) -> list[tuple[Pose2, float]]:
    """Every distinct fit of ``b``'s points into ``a`` (``a_from_b``) whose overlap reaches
    ``min_overlap``, with that overlap."""
    n_small = min(len(a), len(b))
    fits = match_hypotheses(a, b.points_xy, radius_m=radius_m, min_fraction=0.8 * min_overlap)
    out = []
    for m in fits:
        overlap = min(1.0, m.matched_fraction * m.data_points / max(n_small, 1))
        if overlap >= min_overlap:
            out.append((m.pose, overlap))
    return out


def overrule_same_place(
    decision: Decision,
    data_points_xy: FloatArray,
    models: Mapping[int, RoomModel],
    building_from_room: Mapping[int, Pose2],
    map_of: Mapping[int, int] | None = None,
    config: RecognitionConfig = DEFAULT_RECOGNITION,
) -> Decision:
    """The map overrules ``decide``'s same-place test, which does not know it.

    A same-place pair of a recognition (``Decision.same_place``) of two rooms the map relates
    (``building_from_room``, ``map_of`` as in :func:`find_look_alikes`) at another transform
    (beyond ``same_pose_m`` / ``same_pose_rad``) is two places: the look-alikes
    :func:`find_look_alikes` records. The data must then tell them apart as ``decide``'s step
    5 does: of the data cells one of the two fits matches and the other does not, the winner's
    must outnumber the other's by ``rival_z`` standard errors of a sign test; else the answer
    is ``ambiguous``, discriminating where the two models differ in the data frame (nowhere
    for exact copies: nothing the robot sees tells them apart).
    """
    if decision.outcome != "recognized" or decision.match is None or decision.room_id is None:
        return decision
    known = RoomMap(building_from_room, map_of)
    frames = known.building_from_room
    apart = [
        p
        for p in decision.same_place
        if known.related(p.room_id, p.other_id)
        and not p.room_from_other.within(
            frames[p.room_id].inverse() @ frames[p.other_id],
            config.same_pose_m,
            config.same_pose_rad,
        )
    ]
    mine = models[decision.room_id]
    cells = occupied_cells(data_points_xy, cell_size_m=mine.cell_size_m)
    room_from_data = decision.match.pose
    rivals = [
        p
        for p in apart
        if not _told_apart(mine, models[p.other_id], room_from_data, p, cells, config)
    ]
    if not rivals:
        return decision
    seen = room_from_data.inverse()
    places = [
        differences(
            seen.apply(mine.points_xy),
            (seen @ p.room_from_other).apply(models[p.other_id].points_xy),
            config.radius_m,
        )
        for p in rivals
    ]
    kept = tuple(p for p in decision.same_place if p not in rivals)
    return replace(
        decision, outcome="ambiguous", discriminating=np.concatenate(places), same_place=kept
    )


def _told_apart(
    mine: RoomModel,
    other: RoomModel,
    room_from_data: Pose2,
    pair: SamePlace,
    cells: FloatArray,
    config: RecognitionConfig,
) -> bool:
    """The sign test of ``decide``'s step 5 between the winner's fit and the other room's fit
    at the pair's transform."""
    other_from_data = pair.room_from_other.inverse() @ room_from_data
    win = cells_hit(mine, room_from_data, cells, config.radius_m)
    alt = cells_hit(other, other_from_data, cells, config.radius_m)
    return told_apart(win, alt, config.rival_z)
