"""Finding and merging room models of the same place (memo, Section 7).

A robot that fails to recognize a room it knows (a false negative) starts a new model
of it. A background process compares the models with each other and merges the ones
that turn out to be the same place.

Two models ``a`` and ``b`` are duplicates when

1. each recognizes the other: ``a``'s best fit to ``b``'s points and ``b``'s best fit
   to ``a``'s points both reach ``threshold`` *overlap* (below);
2. each fit is pinned down: no other distinct fit of the same two models matches
   ``rival_ratio`` (0.9) of its share (a symmetric room or a corridor would merge at
   the wrong pose, or merge two rooms that are only alike);
3. the two fits agree: ``a_from_b`` composed with ``b_from_a`` is the identity within
   ``max_pose_disagreement_m`` and ``max_angle_disagreement_rad``;
4. what each should have seen of the other is there: of the points of one model
   that the other's scan had an open line of sight to (see
   :func:`roomrec_core.same_place.view_agreement`), at
   least ``min_view_agreement`` have a partner. This is the negative evidence the
   match score alone lacks: two rooms of the same shape match well on their walls,
   but their clutter differs.

The transform is the mean of the two fits, refined by least squares over mutual
nearest neighbours.

Measured on ``sim.make_building`` rooms (120 rooms plus second views of 15 of them,
each model one scan; 11 s for the 135 models): with ``min_view_agreement`` 0.75, 10 of
the 15 true pairs were found and 1 pair of different rooms; at 0.8 (the default) 5 of
the 15 and no false pair. A false merge corrupts the map, a missed one only waits for
the models to grow (the job runs again), hence the conservative default.

Overlap
-------
``Match.matched_fraction`` is relative to the data's points, so a small model seen as
data inside a large one scores high while the large one seen as data inside the small
one scores low, though both describe the same place (the large one has simply seen
more of it). The overlap used here divides the matched data points by the size of
the *smaller* of the two models::

    overlap(a <- b) = matched data points of match(a, b) / min(len(a), len(b))

(capped at 1). For models of equal size it is the memo's matched share, so the test
reduces to "each recognizes the other above the threshold"; a model that lies inside
a larger one is found as its duplicate in both directions. Models with fewer than
``min_points`` points are never paired (there is too little to tell places apart).

Survivor
--------
The heavier model (sum of point weights: it has absorbed more data) survives; on
equal weight, the older one (lower id). The pair's ``survivor_from_absorbed`` maps
points of the absorbed model's frame into the survivor's frame; it is the mean of the
two fits' estimates.

Each call pairs a room at most once: candidate pairs are taken greedily by quality
(the smaller of the two overlaps). With many rooms, each room's candidates come from
the lost-mode index (:func:`roomrec_core.index.prerank`) instead of all other rooms.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial

from roomrec_core.geometry import Pose2, wrap_angle
from roomrec_core.index import prerank
from roomrec_core.model import DEFAULT_CONFIG, MaintenanceConfig, RoomModel, merge_models
from roomrec_core.recognize import Match, match_hypotheses
from roomrec_core.same_place import refine_transform, view_agreement


@dataclass(frozen=True)
class DuplicatePair:
    """Two models of the same place.

    Attributes
    ----------
    survivor_id, absorbed_id : int
        The model that stays and the one merged into it.
    survivor_from_absorbed : Pose2
        Maps points of the absorbed model's frame into the survivor's frame.
    overlap : float
        The smaller of the two overlaps (see the module notes), in [0, 1].
    """

    survivor_id: int
    absorbed_id: int
    survivor_from_absorbed: Pose2
    overlap: float = 1.0

    @classmethod
    def oriented(
        cls,
        id_a: int,
        a: RoomModel,
        id_b: int,
        b: RoomModel,
        a_from_b: Pose2,
        overlap: float = 1.0,
    ) -> DuplicatePair:
        """The pair of ``a`` and ``b`` with the heavier model (total weight; the lower id on
        a tie) as the survivor."""
        weight_a, weight_b = float(a.weights.sum()), float(b.weights.sum())
        if weight_a > weight_b or (weight_a == weight_b and id_a < id_b):
            return cls(id_a, id_b, a_from_b, overlap)
        return cls(id_b, id_a, a_from_b.inverse(), overlap)


def _overlap(m: Match, n_small: int) -> float:
    return min(1.0, m.matched_fraction * m.data_points / max(n_small, 1))


def _mean_pose(p: Pose2, q: Pose2) -> Pose2:
    theta = wrap_angle(p.theta + 0.5 * wrap_angle(q.theta - p.theta))
    return Pose2(0.5 * (p.x + q.x), 0.5 * (p.y + q.y), theta)


def _pinned_fit(
    model: RoomModel, data: RoomModel, threshold: float, rival_ratio: float
) -> Match | None:
    """The best fit of ``model`` to ``data``'s points, if it reaches ``threshold``
    overlap and no other distinct fit scores ``rival_ratio`` of it."""
    n_small = min(len(model), len(data))
    fits = match_hypotheses(model, data.points_xy, min_fraction=rival_ratio * threshold)
    if not fits or _overlap(fits[0], n_small) < threshold:
        return None
    best = max(fits, key=lambda m: m.matched_fraction)
    rivals = [m for m in fits if m is not best]
    if any(m.matched_fraction >= rival_ratio * best.matched_fraction for m in rivals):
        return None
    return best


def check_pair(
    id_a: int,
    a: RoomModel,
    id_b: int,
    b: RoomModel,
    *,
    threshold: float = 0.7,
    max_pose_disagreement_m: float = 0.3,
    max_angle_disagreement_rad: float = math.radians(3.0),
    min_points: int = 10,
    rival_ratio: float = 0.9,
    min_view_agreement: float = 0.8,
    radius_m: float = 0.3,
) -> DuplicatePair | None:
    """Whether models ``a`` and ``b`` are the same place; the pair if so.

    Parameters and criteria as in :func:`find_duplicates`.
    """
    n_small = min(len(a), len(b))
    if n_small < min_points:
        return None
    # 1. each recognizes the other, at one pose that is pinned down
    ab = _pinned_fit(a, b, threshold, rival_ratio)  # pose: a_from_b
    if ab is None:
        return None
    ba = _pinned_fit(b, a, threshold, rival_ratio)  # pose: b_from_a
    if ba is None:
        return None
    # 2. the two fits agree with each other
    loop = ab.pose @ ba.pose
    if (
        math.hypot(loop.x, loop.y) > max_pose_disagreement_m
        or abs(loop.theta) > max_angle_disagreement_rad
    ):
        return None
    a_from_b = refine_transform(a.points_xy, b.points_xy, _mean_pose(ab.pose, ba.pose.inverse()))
    # 3. what each should see of the other is there
    view = min(
        view_agreement(a, b, a_from_b, radius_m),
        view_agreement(b, a, a_from_b.inverse(), radius_m),
    )
    if view < min_view_agreement:
        return None
    quality = min(_overlap(ab, n_small), _overlap(ba, n_small), view)
    return DuplicatePair.oriented(id_a, a, id_b, b, a_from_b, quality)


def find_duplicates(
    models: Mapping[int, RoomModel],
    *,
    threshold: float = 0.7,
    max_pose_disagreement_m: float = 0.3,
    max_angle_disagreement_rad: float = math.radians(3.0),
    min_points: int = 10,
    rival_ratio: float = 0.9,
    min_view_agreement: float = 0.8,
    candidates_per_room: int = 4,
    all_pairs_up_to: int = 24,
) -> list[DuplicatePair]:
    """Pairs of room models that describe the same place.

    Parameters
    ----------
    models : mapping of int to RoomModel
        Room id -> model, each in its own frame.
    threshold : float
        Least overlap, in both directions (see the module notes), in (0, 1].
    max_pose_disagreement_m, max_angle_disagreement_rad : float
        How far ``a_from_b @ b_from_a`` may be from the identity.
    min_points : int
        Models with fewer points are never paired.
    rival_ratio : float
        A fit is not pinned down when another distinct fit of the same two models
        matches at least this share of its matched fraction (a symmetric room, a
        corridor): such a pair is not merged.
    min_view_agreement : float
        Least share, both ways, of one model's points within the other's reach (see
        the module notes) that the other has too.
    candidates_per_room : int
        With more than ``all_pairs_up_to`` rooms, each room is checked only against
        the rooms the lost-mode index ranks best for its points.
    all_pairs_up_to : int
        Up to this many rooms, every pair is checked.

    Returns
    -------
    list of DuplicatePair
        Best overlap first; no room appears in two pairs.
    """
    _check_criteria(threshold, max_pose_disagreement_m, max_angle_disagreement_rad)
    # 1. candidate pairs: all of them for few rooms, else the index's best per room
    pairs = candidate_pairs(models, min_points, candidates_per_room, all_pairs_up_to)
    # 2. the two-way check of every candidate pair
    check = partial(
        check_pair,
        threshold=threshold,
        max_pose_disagreement_m=max_pose_disagreement_m,
        max_angle_disagreement_rad=max_angle_disagreement_rad,
        min_points=min_points,
        rival_ratio=rival_ratio,
        min_view_agreement=min_view_agreement,
    )
    found = [p for a, b in sorted(pairs) if (p := check(a, models[a], b, models[b])) is not None]
    # 3. greedy by quality: a room is merged at most once per call
    return _greedy(found)


def _check_criteria(
    threshold: float, max_pose_disagreement_m: float, max_angle_disagreement_rad: float
) -> None:
    """Raise ``ValueError`` for criteria :func:`find_duplicates` cannot use."""
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    if max_pose_disagreement_m < 0.0 or max_angle_disagreement_rad < 0.0:
        raise ValueError("max_pose_disagreement_m and max_angle_disagreement_rad must be >= 0")


def candidate_pairs(
    models: Mapping[int, RoomModel],
    min_points: int,
    candidates_per_room: int,
    all_pairs_up_to: int,
) -> set[tuple[int, int]]:
    """The pairs ``(a, b)``, ``a < b``, of models with ``min_points`` points worth checking.

    Every pair when there are at most ``all_pairs_up_to`` such models; else each model
    with the ``candidates_per_room`` models the lost-mode index ranks best for its points.
    """
    if candidates_per_room < 1:
        raise ValueError(f"candidates_per_room must be >= 1, got {candidates_per_room}")
    ids = [i for i, m in models.items() if len(m) >= min_points]
    pairs: set[tuple[int, int]] = set()
    if len(ids) <= all_pairs_up_to:
        pairs = {(a, b) for n, a in enumerate(ids) for b in ids[n + 1 :]}
    else:
        eligible = {i: models[i] for i in ids}
        for a in ids:
            for b in prerank(eligible, models[a].points_xy, keep=candidates_per_room + 1):
                if b != a:
                    pairs.add((min(a, b), max(a, b)))
    return pairs


def _greedy(found: list[DuplicatePair]) -> list[DuplicatePair]:
    """The pairs by quality (best overlap first), skipping any with a room already taken."""
    found.sort(key=lambda p: (-p.overlap, p.survivor_id, p.absorbed_id))
    used: set[int] = set()
    out = []
    for pair in found:
        if pair.survivor_id in used or pair.absorbed_id in used:
            continue
        used.update((pair.survivor_id, pair.absorbed_id))
        out.append(pair)
    return out


def merge_duplicate(
    survivor: RoomModel,
    absorbed: RoomModel,
    pair: DuplicatePair,
    *,
    config: MaintenanceConfig = DEFAULT_CONFIG,
) -> RoomModel:
    """Merge the absorbed model into the survivor, in the survivor's frame.

    Parameters
    ----------
    survivor, absorbed : RoomModel
        The models named by ``pair.survivor_id`` and ``pair.absorbed_id``.
    pair : DuplicatePair
        From :func:`find_duplicates`; its transform brings ``absorbed`` into the
        survivor's frame.
    config : MaintenanceConfig
        Weighting scheme and pruning of the merge.

    Returns
    -------
    RoomModel
        The merged model (see :func:`roomrec_core.model.merge_models`).
    """
    return merge_models(survivor, absorbed, pair.survivor_from_absorbed, config=config)
