"""Recognition: ``match`` one model against data, ``decide`` among candidate rooms.

``match`` is the memo's section 4: initial alignments from Hough line pairs (and a coarse
rotation search where a room has too few lines), each refined by correspondences + weighted
least squares, the best fit being the one that matches the most model points (ties: the
lowest transform variance).

``decide`` applies the memo's rule (the room whose fit matches the largest share of the data,
above a threshold) and then refuses to answer when the answer is not pinned down. Its steps:
(1) in lost mode (more than ``prerank_keep`` candidates) the cheap index keeps the
``prerank_keep`` most promising rooms; (2) every kept room is matched and all its distinct
fits are kept; (3) the memo's rule: the fit matching the largest share of the data wins, if
that share reaches ``threshold``; (4) the answer must be pinned down. Any other fit that is
not the same place and whose share is within ``rival_z`` standard errors of the winner's
(``sqrt(p (1 - p) / N)`` for a share ``p`` of ``N`` data cells: statistically as good) makes
the outcome ``ambiguous``; so does the winner's fit when the data slid by more than
``same_pose_m`` at the same rotation (then settled by least squares) still scores
``slide_ratio`` of it (a corridor). Two fits are the same place when they are the same room
at nearly the same pose (``same_pose_m``, ``same_pose_rad``), or two rooms whose points,
mapped into the data frame, agree (each has at least ``same_place_agreement`` of its points
within ``radius_m`` of the other's) and that fit each other best, and unambiguously, at the
implied transform, or by the duplicate finder's own test at that transform
(:func:`roomrec_core.same_place.same_place_at`: the two models overlap by ``threshold`` of the
smaller and agree on what each should have seen, ``same_place_view_agreement``, both bars capped
by the weaker fit's share less ``rival_z`` of its standard errors: two noisy views of one place
agree no better than the data agrees with either); the answer is
then the better fit, and the pair is handed on in ``Decision.same_place`` for the merge job.
Another pose of the same room is never the same place (a corridor that slides, a symmetric room
that turns). (5) A room's known look-alikes (``look_alikes``, found in advance by
:func:`roomrec_core.look_alikes.find_look_alikes`): a winner with no rival must still be told
apart from each. The look-alike puts the data at its own pose (the winner's pose carried over
by the look-alike transform, settled by least squares); of the data cells that only one of the
two fits matches (the discriminating places the data saw), those matching the winner must
outnumber the others by ``rival_z`` standard errors of a sign test, else, when the look-alike
itself fits the data above ``threshold``, the answer is ``ambiguous`` with the places where the
two differ.

With the robot's map (``room_map``, :class:`roomrec_core.same_place.RoomMap`), the map settles
whether fits of two rooms it relates are one place (they put the data at one place of the map,
within ``same_pose_m`` / ``same_pose_rad``), in steps 4 and 5, instead of the tests above; and
(6) a place of the map known to look like the winner's (a look-alike sharing ``threshold`` of
the smaller view relates a room of the one to a room of the other at the transform their fits
imply) whose best fit reaches ``threshold`` must be beaten by ``rival_z`` standard errors of the
difference of the two shares, else the answer is ``ambiguous``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from roomrec_core import align, fit, kernels, viewpoints
from roomrec_core.geometry import FloatArray, Pose2, as_points, wrap_angle
from roomrec_core.grid import CELL_SIZE_M, occupied_cells
from roomrec_core.index import prerank
from roomrec_core.model import RoomModel
from roomrec_core.same_place import LookAlike, RoomMap, SamePlace, same_place_at

MIN_COMPARABLE_SHARE = 0.5
"""Least number of comparable points on each side, as a share of the data's points, for the
viewpoint-aware share (else the memo's, over all the data): a fit never rests on a minority
of what the robot saw."""

Outcome = Literal["recognized", "ambiguous", "unrecognized"]


@dataclass(frozen=True)
class RecognitionConfig:
    """The knobs of :func:`decide` (and the match radius of :func:`match`), in one place.

    Attributes
    ----------
    threshold : float
        Least share of data points matched for a recognition (the memo's 0.70), in (0, 1].
    radius_m : float
        Match radius of a model-data point pair, metres.
    prerank_keep : int
        Rooms the lost-mode index keeps for the full fit. With 8, ``roomrec eval carmen``
        gave the same decisions as fitting every model on all four real logs.
    rival_z : float
        A rival fit within this many standard errors of the winner's share is as good.
    same_place_agreement : float
        Least share of each of two rooms' points, mapped into the data frame, within
        ``radius_m`` of the other's for the two fits to be one place.
    same_pose_m, same_pose_rad : float
        Two fits of one room closer than this are one pose.
    slide_ratio : float
        The winner's fit slid away by more than ``same_pose_m`` scoring this share of it
        makes the outcome ambiguous (a corridor).
    maximize_share : bool
        Fit with ``match``'s share search (``match_hypotheses(maximize_share=True)``). Off:
        on the four real logs it raised wrong places' shares more than the right ones'
        (more ambiguous answers, one false recognition in aces; see the README).
    same_place_view_agreement : float
        Least view agreement, both ways, of two rooms' models under the transform two fits
        imply for them to be one place (the duplicate finder's ``min_view_agreement``).
    """

    threshold: float = 0.7
    radius_m: float = 0.3
    prerank_keep: int = 8
    rival_z: float = 2.0
    same_place_agreement: float = 0.6
    same_pose_m: float = 0.5
    same_pose_rad: float = math.radians(5.0)
    slide_ratio: float = 0.85
    maximize_share: bool = False
    same_place_view_agreement: float = 0.8

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1], got {self.threshold}")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m must be a positive distance in metres, got {self.radius_m}")


DEFAULT_RECOGNITION = RecognitionConfig()


@dataclass(frozen=True)
class Match:
    """The best fit of one model to one data set.

    Attributes
    ----------
    pose : Pose2
        The data (scan) frame expressed in the model (room) frame:
        ``p_model = pose.apply(p_data)``.
    matched_fraction : float
        Share of data points (occupied cells) with a model point within the match radius.
    matched_points : int
        Number of model points matched by a data point.
    data_points : int
        Number of data points (occupied cells).
    variance : float
        Transform variance: sum of squared model-to-nearest-data distances over
        matched model points, divided by (matched_points - 1), in m^2.
    comparable_points : int or None
        When the share is viewpoint-aware (``decide`` against a model that knows its
        viewpoints, :func:`viewpoint_scored`): the data and model points each side could
        have seen, over which ``matched_fraction`` is taken; ``None`` when it is the memo's
        share, over all ``data_points``.
    memo_fraction : float or None
        When the share is viewpoint-aware: the memo's share of the same fit, over all
        ``data_points`` (what the same-place test's overlap is comparable with); ``None``
        when ``matched_fraction`` is that share.
    share_pose : Pose2 or None
        When the share search found more matched data near ``pose`` than at it
        (:func:`match`'s ``maximize_share``): the pose at which ``matched_fraction`` is
        counted. ``pose`` stays the better pose estimate and ``matched_points`` and
        ``variance`` are its. ``None``: the share is counted at ``pose``.
    pose_fraction : float or None
        With ``share_pose``: the share counted at ``pose`` itself (what a merge at ``pose``
        rests on, :meth:`at_pose`).
    """

    pose: Pose2
    matched_fraction: float
    matched_points: int
    data_points: int
    variance: float
    comparable_points: int | None = None
    memo_fraction: float | None = None
    share_pose: Pose2 | None = None
    pose_fraction: float | None = None

    def at_pose(self) -> Match:
        """This fit with the share counted at ``pose`` (itself when it is): a merge at
        ``pose`` is decided on what the data matches there, not on the best share of the
        pose's neighbourhood, which raises wrong fits' shares too."""
        if self.share_pose is None or self.pose_fraction is None:
            return self
        return replace(
            self, matched_fraction=self.pose_fraction, share_pose=None, pose_fraction=None
        )


@dataclass(frozen=True)
class Candidate:
    room_id: int
    match: Match


@dataclass(frozen=True)
class Decision:
    """Outcome of recognition over a set of candidate rooms.

    Attributes
    ----------
    outcome : {"recognized", "ambiguous", "unrecognized"}
    room_id : int or None
        The recognized room (or, when ambiguous, the best-scoring one).
    match : Match or None
        The match for ``room_id``.
    candidates : tuple of Candidate
        Every candidate that produced a match, best first.
    discriminating : ndarray, shape (K, 2)
        When ambiguous: places in the data (scan) frame where the competing
        hypotheses disagree; empty otherwise.
    fits : tuple of Candidate
        Every distinct fit of every kept room (several per room where its model fits the
        data at several poses), best share first: a tracker's starting hypotheses.
    same_place : tuple of SamePlace
        Rooms whose fits were as good as the answer's and turned out to be its place (the
        duplicate finder's test at the transform the two fits imply): for the merge job.
    """

    outcome: Outcome
    room_id: int | None
    match: Match | None
    candidates: tuple[Candidate, ...] = ()
    discriminating: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    fits: tuple[Candidate, ...] = ()
    same_place: tuple[SamePlace, ...] = ()


def _as_cells(model: RoomModel, data_points_xy: ArrayLike) -> FloatArray:
    return occupied_cells(
        as_points(data_points_xy, name="data_points_xy"), cell_size_m=model.cell_size_m
    )


def _to_match(q: fit.FitQuality, pose: Pose2) -> Match:
    return Match(
        pose=pose,
        matched_fraction=q.matched_fraction,
        matched_points=q.matched_model_points,
        data_points=q.data_points,
        variance=q.variance_m2,
    )


def _memo_order(m: Match) -> tuple[float, float]:
    return (-m.matched_points, m.variance)


class _Knobs(NamedTuple):
    """The search parameters of :func:`match_hypotheses`."""

    radius_m: float
    n_guesses: int
    min_line_guesses: int
    n_vote_rotations: int
    prescore_points: int
    distinct_m: float
    distinct_rad: float
    min_fraction: float
    max_optima: int
    maximize_share: bool


def match_hypotheses(
    model: RoomModel,
    data_points_xy: ArrayLike,
    *,
    radius_m: float = 0.3,
    n_guesses: int = 10,
    min_line_guesses: int = 8,
    n_vote_rotations: int = 3,
    prescore_points: int = 32,
    distinct_m: float = 0.3,
    distinct_rad: float = math.radians(3.0),
    min_fraction: float = 0.0,
    max_optima: int = 4,
    data_lines: align.Lines | None = None,
    data_are_cells: bool = False,
    maximize_share: bool = False,
) -> tuple[Match, ...]:
    """Every distinct local optimum of the fit of ``model`` to the data, best first.

    Parameters
    ----------
    model : RoomModel
        The room model (room frame).
    data_points_xy : array_like, shape (N, 2)
        Data points in the scan frame, metres: reduced to occupied cells, unless
        ``data_are_cells`` (they already are the cells of the model's grid).
    radius_m : float
        Match radius of a model-data point pair in the final fit (one cell).
    n_guesses, min_line_guesses, n_vote_rotations, prescore_points, max_optima : int
        Guesses refined by least squares (the memo's ten); fewer line-pair alignments than
        ``min_line_guesses`` add the coarse rotation search; dominant rotations voted; data
        points that rank the guesses (early rejection); most distinct optima kept.
    distinct_m, distinct_rad : float
        Refined poses closer than this are one optimum.
    min_fraction : float
        Give up early (nothing) when no guess brings 60 % of this share of the data within
        twice the radius, or no refined fit reaches 90 % of it: the fit cannot reach it.
    data_lines : Lines, optional
        The data's Hough lines when already computed (``decide``: one data set, many rooms).
    maximize_share : bool
        The share searches of :func:`match` (the two best fits moved, the best one's share).

    Returns
    -------
    tuple of Match
        Distinct fits by the memo's rule (most matched model points, then lowest variance);
        empty when no alignment could be formed.
    """
    data = (
        as_points(data_points_xy, name="data_points_xy")
        if data_are_cells
        else _as_cells(model, data_points_xy)
    )
    if len(data) < 3 or len(model) < 3:
        return ()
    lookup = fit.model_lookup(model)
    search = (radius_m, n_guesses, min_line_guesses, n_vote_rotations, prescore_points)
    knobs = _Knobs(*search, distinct_m, distinct_rad, min_fraction, max_optima, maximize_share)
    start = _ranked_guesses(model, lookup, data, data_lines, knobs)
    return () if start is None else _optima(lookup, data, start, knobs)


def _ranked_guesses(
    model: RoomModel,
    lookup: fit.ModelLookup,
    data: FloatArray,
    data_lines: align.Lines | None,
    knobs: _Knobs,
) -> FloatArray | None:
    """Steps 1-2 of :func:`match_hypotheses`: the initial alignments, the best
    ``n_guesses`` of them by inliers of a data subsample; ``None`` when there is none or the
    best falls short of ``min_fraction``."""
    # 1. initial alignments: line pairs (memo), and votes for the dominant rotations
    m_lines = align.model_lines(model)
    d_lines = align.hough_lines(data) if data_lines is None else data_lines
    guesses, right_angle_err = align.line_pair_guesses(m_lines, d_lines)
    rot = align.rotation_candidates(m_lines, d_lines, n_rotations=knobs.n_vote_rotations)
    rot = np.concatenate((rot, rot + math.pi))
    sub = data[:: max(1, len(data) // knobs.prescore_points)]
    voted = align.translation_vote_guesses(lookup.points_xy, sub, rot)
    guesses = np.concatenate((guesses, voted))
    right_angle_err = np.concatenate((right_angle_err, np.zeros(len(voted))))
    if len(guesses) < knobs.min_line_guesses:
        extra, _ = align.rotation_search_guesses(lookup, data, radius_m=knobs.radius_m)
        guesses = np.concatenate((guesses, extra))
        right_angle_err = np.concatenate((right_angle_err, np.full(len(extra), math.pi)))
    if len(guesses) == 0:
        return None

    # 2. early rejection: rank guesses by inliers of a data subsample, memo's angle rank on ties
    step = max(1, len(data) // knobs.prescore_points)
    score = fit.count_inliers(lookup, data[::step], guesses, radius_m=2 * knobs.radius_m)
    if score.max() < 0.6 * knobs.min_fraction * len(data[::step]):
        return None
    order = np.lexsort((right_angle_err, -score))[: knobs.n_guesses]
    ranked: FloatArray = guesses[order]
    return ranked


def _optima(
    lookup: fit.ModelLookup, data: FloatArray, start: FloatArray, knobs: _Knobs
) -> tuple[Match, ...]:
    """Steps 3-4 of :func:`match_hypotheses`: least squares from each kept guess, then the
    distinct optima with their exact quality, ordered by the memo's rule."""
    # 3. correspondences + weighted least squares from each kept guess
    refined = fit.refine_poses(lookup, data, start, final_radius_m=knobs.radius_m)

    # 4. distinct optima, exact quality
    counts = fit.count_inliers(lookup, data, refined, radius_m=knobs.radius_m)
    if counts.max(initial=0) < 0.9 * knobs.min_fraction * len(data):
        return ()  # the refined fits fall short too: skip the exact finish
    kept: list[FloatArray] = []
    for k in np.argsort(-counts, kind="stable"):
        p = refined[k]
        if counts[k] < 3:
            continue
        if any(
            math.hypot(p[0] - q[0], p[1] - q[1]) < knobs.distinct_m
            and abs(wrap_angle(p[2] - q[2])) < knobs.distinct_rad
            for q in kept
        ):
            continue
        kept.append(p)
        if len(kept) == knobs.max_optima:
            break
    return _finished(lookup, data, kept, knobs)


def _finished(
    lookup: fit.ModelLookup, data: FloatArray, kept: list[FloatArray], knobs: _Knobs
) -> tuple[Match, ...]:
    """The kept optima with their exact quality (the two best polished first, and moved to
    the pose of their confidence box matching the most data with ``knobs.maximize_share``),
    one per optimum, ordered by the memo's rule; with ``knobs.maximize_share`` the best
    one's share is the best its pose's neighbourhood offers (:func:`_share_searched`)."""
    out = []
    for k, p in enumerate(kept):
        pose = Pose2(*map(float, p))
        if k < 2:  # the two best by inliers get the exact finish
            pose = fit.polish_pose(lookup, data, pose, radius_m=knobs.radius_m)
            if knobs.maximize_share:
                pose = fit.maximize_share(lookup, data, pose, radius_m=knobs.radius_m)
        out.append(_to_match(fit.fit_quality(lookup, data, pose, radius_m=knobs.radius_m), pose))
    # the exact finish can bring two refined poses to the same optimum: keep the one that
    # matches more of the data (what decide ranks by)
    distinct: list[Match] = []
    for m in sorted(out, key=lambda m: (-m.matched_fraction, *_memo_order(m))):
        if not any(
            math.hypot(m.pose.x - d.pose.x, m.pose.y - d.pose.y) < knobs.distinct_m
            and abs(wrap_angle(m.pose.theta - d.pose.theta)) < knobs.distinct_rad
            for d in distinct
        ):
            distinct.append(m)
    found = sorted(distinct, key=_memo_order)
    if knobs.maximize_share and found:
        found[0] = _share_searched(lookup, data, found[0], knobs.radius_m)
    return tuple(found)


def _share_searched(lookup: fit.ModelLookup, data: FloatArray, m: Match, radius_m: float) -> Match:
    """``m`` with the share the neighbourhood of its pose offers, counted at ``share_pose``
    (:func:`roomrec_core.fit.share_optimum`); the pose, its matched model points and
    variance stay ``m``'s."""
    share_pose, n = fit.share_optimum(lookup, data, m.pose, radius_m=radius_m)
    if n > round(m.matched_fraction * m.data_points):
        return replace(
            m,
            matched_fraction=n / m.data_points,
            share_pose=share_pose,
            pose_fraction=m.matched_fraction,
        )
    return m


def match(
    model: RoomModel,
    data_points_xy: ArrayLike,
    *,
    radius_m: float = DEFAULT_RECOGNITION.radius_m,
    maximize_share: bool = True,
) -> Match | None:
    """Fit ``model`` to the data; ``None`` when no alignment could be formed.

    Parameters
    ----------
    model : RoomModel
        The room model, in the room frame.
    data_points_xy : array_like, shape (N, 2)
        Data points in the scan frame, metres (reduced to one point per occupied cell).
    radius_m : float
        Match radius of a model-data pair.
    maximize_share : bool
        After the least-squares polish, move the pose within its 3-sigma confidence box to
        the pose matching the most data points, the quantity the memo's threshold is
        applied to (:func:`roomrec_core.fit.maximize_share`); then search the wider
        neighbourhood of that pose (0.9 m, 8.6 deg) for the most matched data points
        (:func:`roomrec_core.fit.share_optimum`, a branch and bound): the reported share is
        the count there, at ``Match.share_pose``; the reported pose, matched model points
        and variance stay the bounded pose's, the better pose estimate. A merge at the
        pose is better decided on the share at the pose itself.

    Returns
    -------
    Match or None
        The best fit by the memo's rule; ``Match.pose`` maps data into the model frame.
    """
    found = match_hypotheses(
        model, data_points_xy, radius_m=radius_m, maximize_share=maximize_share
    )
    return found[0] if found else None


@dataclass(frozen=True)
class _Hypothesis:
    room_id: int
    match: Match
    view_xy: FloatArray  # the model's points within reach of the data, in the data frame


def _predicted_view(model: RoomModel, pose: Pose2, data: FloatArray, reach_m: float) -> FloatArray:
    """Model points mapped into the data frame, kept within ``reach_m`` of a data point's range
    disc (the part of the model the data could have seen)."""
    pts = pose.inverse().apply(model.points_xy)
    rng = float(np.max(np.hypot(data[:, 0], data[:, 1])))
    return pts[np.hypot(pts[:, 0], pts[:, 1]) <= rng + reach_m]


def _agreement(a_xy: FloatArray, b_xy: FloatArray, radius_m: float) -> float:
    """Smallest share of either point set with a point of the other within ``radius_m``."""
    if len(a_xy) == 0 or len(b_xy) == 0:
        return 0.0
    da, _ = cKDTree(b_xy).query(a_xy, distance_upper_bound=radius_m)
    db, _ = cKDTree(a_xy).query(b_xy, distance_upper_bound=radius_m)
    return min(float(np.mean(np.isfinite(da))), float(np.mean(np.isfinite(db))))


def differences(a_xy: FloatArray, b_xy: FloatArray, radius_m: float) -> FloatArray:
    """Points of either set with no point of the other within ``radius_m``: where two
    hypotheses predict different features (a ``Decision``'s ``discriminating`` places)."""
    out = []
    for p, q in ((a_xy, b_xy), (b_xy, a_xy)):
        if len(p) == 0:
            continue
        if len(q) == 0:
            out.append(p)
            continue
        d, _ = cKDTree(q).query(p, distance_upper_bound=radius_m)
        out.append(p[~np.isfinite(d)])
    return np.concatenate(out) if out else np.empty((0, 2))


def decide(
    candidates: Mapping[int, RoomModel],
    data_points_xy: ArrayLike,
    threshold: float = DEFAULT_RECOGNITION.threshold,
    *,
    radius_m: float = DEFAULT_RECOGNITION.radius_m,
    prerank_keep: int = DEFAULT_RECOGNITION.prerank_keep,
    rival_z: float = DEFAULT_RECOGNITION.rival_z,
    same_place_agreement: float = DEFAULT_RECOGNITION.same_place_agreement,
    same_pose_m: float = DEFAULT_RECOGNITION.same_pose_m,
    same_pose_rad: float = DEFAULT_RECOGNITION.same_pose_rad,
    slide_ratio: float = DEFAULT_RECOGNITION.slide_ratio,
    maximize_share: bool = DEFAULT_RECOGNITION.maximize_share,
    same_place_view_agreement: float = DEFAULT_RECOGNITION.same_place_view_agreement,
    config: RecognitionConfig | None = None,
    look_alikes: Mapping[int, Sequence[LookAlike]] | None = None,
    room_map: RoomMap | None = None,
) -> Decision:
    """Recognize the data among ``candidates`` (room id -> model); the steps are in the
    module docstring.

    Parameters
    ----------
    candidates : mapping of int to RoomModel
        The rooms to consider.
    data_points_xy : array_like, shape (N, 2)
        Data points in the scan frame, metres.
    threshold, radius_m, prerank_keep, rival_z, same_place_agreement, same_pose_m, \
same_pose_rad, slide_ratio, maximize_share, same_place_view_agreement
        The knobs, as described in :class:`RecognitionConfig` (and with its defaults).
    config : RecognitionConfig, optional
        Every knob at once, the separate arguments left at their defaults (else ``TypeError``).
    look_alikes : mapping of int to sequence of LookAlike, optional
        Each room's known look-alikes (step 5); those not among ``candidates`` are ignored.
    room_map : RoomMap, optional
        The map's frames of the rooms it relates (one place or not, steps 4-5; places, 6).

    Returns
    -------
    Decision
        When ambiguous, ``discriminating``: where winner and rivals differ (where to look).
    """
    knobs = (threshold, radius_m, prerank_keep, rival_z, same_place_agreement, same_pose_m)
    loose = RecognitionConfig(
        *knobs, same_pose_rad, slide_ratio, maximize_share, same_place_view_agreement
    )
    if config is not None and loose != DEFAULT_RECOGNITION:
        raise TypeError("give decide its knobs either as arguments or as config, not both")
    config = loose if config is None else config
    cell = next(iter(candidates.values())).cell_size_m if candidates else CELL_SIZE_M
    data = occupied_cells(as_points(data_points_xy, name="data_points_xy"), cell_size_m=cell)
    if not candidates or len(data) < 3:
        return Decision("unrecognized", None, None)
    # 1. lost mode: pre-rank with the cheap index, fit only the most promising rooms
    ids = list(candidates)
    if len(ids) > config.prerank_keep:
        ids = prerank(candidates, data, keep=config.prerank_keep)
    # 2. all distinct fits of every kept room; 3 and 4: judge them
    hyps = _all_fits(candidates, ids, data, cell, config)
    return _judge(hyps, candidates, data, config, look_alikes, room_map)


def _all_fits(
    candidates: Mapping[int, RoomModel],
    ids: list[int],
    data: FloatArray,
    cell: float,
    config: RecognitionConfig,
) -> list[_Hypothesis]:
    """Step 2 of :func:`decide`: every distinct fit of every room in ``ids`` to the ``data``
    (occupied cells of size ``cell``)."""
    hyps: list[_Hypothesis] = []
    data_lines = align.hough_lines(data)
    # match_hypotheses reduces its data to cells of the model's grid: do it once here
    cells_of = {cell: occupied_cells(data, cell_size_m=cell)}
    for rid in ids:
        model = candidates[rid]
        if model.cell_size_m not in cells_of:
            cells_of[model.cell_size_m] = occupied_cells(data, cell_size_m=model.cell_size_m)
        found = match_hypotheses(
            model,
            cells_of[model.cell_size_m],
            radius_m=config.radius_m,
            min_fraction=0.8 * config.threshold,
            data_lines=data_lines,
            data_are_cells=True,
            maximize_share=config.maximize_share,
        )
        for m in found:
            m = viewpoint_scored(model, m, data, radius_m=config.radius_m)
            hyps.append(_Hypothesis(rid, m, _predicted_view(model, m.pose, data, 2 * cell)))
    return hyps


def viewpoint_scored(model: RoomModel, found: Match, data: FloatArray, *, radius_m: float) -> Match:
    """``found`` with its share taken over what each side could have seen of the other.

    The memo's share counts every data point: one the model could never have seen (out of
    range of the spots its scans were taken from, or hidden behind what they saw) counts
    against the match as a contradiction would. Here the share is over the *comparable*
    points of both sides: the data points in the region the model's viewpoints observed,
    and the model points in the region the data observed from its own origin (the robot;
    :func:`roomrec_core.viewpoints.comparable_mask`, a matched point always comparable);
    the share is the part of them, data and model points together, with a point of the
    other side within ``radius_m``. Counting the model's side too keeps a model that the
    data contradicts where it *did* look (its features absent from the data) from passing
    on the little data it shares. A model point counts in proportion to its weight (the
    confidence the memo's weighted models put in it, Section 6): a weighted model's side is
    its matched weight over its comparable weight, times its comparable points; a point seen
    on one visit of ten, that the data does not see, weighs less against the match than one
    seen on every visit (a unit-weight model: every point counts once). The share stays the
    memo's, over all the data, when the
    model knows no viewpoints or when, on either side, fewer points are comparable than
    ``MIN_COMPARABLE_SHARE`` of the data (a share never rests on a minority of what the
    robot saw).

    Parameters
    ----------
    model : RoomModel
        The model (room frame), with its ``viewpoints_xy``.
    found : Match
        A fit of the model to ``data``.
    data : ndarray, shape (N, 2)
        The data's occupied cells, scan frame (origin where the data was taken), metres.
    radius_m : float
        Match radius (also the margin of the observed regions), metres.

    Returns
    -------
    Match
        ``found`` with ``matched_fraction`` the share over the comparable points and
        ``comparable_points`` their number (data and model points); ``found`` itself when
        the memo's share stands.
    """
    if len(model.viewpoints_xy) == 0 or len(data) == 0:
        return found
    data_hit, data_seen, model_hit, model_seen = _comparable(model, found.pose, data, radius_m)
    # too little comparable on either side: the memo's share stands
    n_data, n_model = int(np.count_nonzero(data_seen)), int(np.count_nonzero(model_seen))
    if min(n_data, n_model) < MIN_COMPARABLE_SHARE * len(data):
        return found
    # the share of both, the model's points weighed by their confidence
    weights = np.asarray(model.weights, dtype=np.float64)
    seen_weight = float(np.sum(weights[model_seen]))
    model_hits = float(np.sum(weights[model_hit])) * n_model / seen_weight if seen_weight else 0.0
    hits = int(np.count_nonzero(data_hit)) + model_hits
    return replace(
        found,
        matched_fraction=hits / (n_data + n_model),
        comparable_points=n_data + n_model,
        memo_fraction=found.matched_fraction,
    )


def _comparable(
    model: RoomModel, pose: Pose2, data: FloatArray, radius_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For :func:`viewpoint_scored`: which data cells are matched and comparable (in the
    region the model's viewpoints observed), and which model points are matched and
    comparable (in the region the data observed from its origin), at ``pose``."""
    # 1. the data the model's viewpoints could have seen, and which of it is matched
    data_room = pose.apply(data)
    data_hit = _matched(data_room, model.points_xy, radius_m)
    data_seen = data_hit | viewpoints.comparable_mask(
        model.points_xy, model.viewpoints_xy, data_room, margin_m=radius_m
    )
    # 2. the model the data could have seen from where it was taken, and which is matched
    model_in_data = pose.inverse().apply(model.points_xy)
    model_hit = _matched(model_in_data, data, radius_m)
    model_seen = model_hit | viewpoints.comparable_mask(
        data, np.zeros((1, 2)), model_in_data, margin_m=radius_m
    )
    return data_hit, data_seen, model_hit, model_seen


def _matched(query_xy: FloatArray, ref_xy: FloatArray, radius_m: float) -> np.ndarray:
    """Which query points have a reference point within ``radius_m`` (exact)."""
    dist, _ = kernels.nearest_within(
        np.ascontiguousarray(query_xy[:, 0]),
        np.ascontiguousarray(query_xy[:, 1]),
        np.ascontiguousarray(ref_xy[:, 0]),
        np.ascontiguousarray(ref_xy[:, 1]),
        float(radius_m),
    )
    out: np.ndarray = np.isfinite(dist)
    return out


def _slide_rival(
    model: RoomModel,
    data: FloatArray,
    pose: Pose2,
    *,
    radius_m: float,
    exclude_m: float,
    exclude_rad: float,
    reach_m: float = 3.0,
    step_m: float = 0.15,
    n_seeds: int = 12,
) -> tuple[Pose2, float]:
    """The best score of the data slid away from ``pose`` by more than ``exclude_m``.

    Scores (grid-approximate inlier counts) every translation of the data up to ``reach_m``
    on a ``step_m`` grid at the fit's rotation, lets the ``n_seeds`` best slid poses settle by
    least squares, and returns the best one that stays away from ``pose`` (by ``exclude_m``
    or ``exclude_rad``) with the ratio of its score to the score at ``pose``. A corridor
    slides: the ratio stays near 1.
    """
    lookup = fit.model_lookup(model)
    g = np.arange(-reach_m, reach_m + 1e-9, step_m)
    gx, gy = np.meshgrid(g, g)
    sx, sy = gx.ravel(), gy.ravel()
    poses = np.column_stack((pose.x + sx, pose.y + sy, np.full(len(sx), pose.theta)))
    counts = kernels.slide_counts(
        np.ascontiguousarray(data[:, 0]),
        np.ascontiguousarray(data[:, 1]),
        lookup.cell_dist_m.ravel(),
        *fit.grid_args(lookup),
        pose.x,
        pose.y,
        pose.theta,
        g,
        float(radius_m),
    )
    far = np.flatnonzero(np.hypot(sx, sy) > exclude_m)
    # the best few slid poses, then let them settle into their own optimum
    seeds = far[np.argsort(-counts[far], kind="stable")[:n_seeds]]
    settled = fit.refine_poses(lookup, data, poses[seeds], final_radius_m=radius_m)
    here = np.array([[pose.x, pose.y, pose.theta]])
    settled_counts = fit.count_inliers(lookup, data, settled, radius_m=radius_m)
    base = int(fit.count_inliers(lookup, data, here, radius_m=radius_m)[0])
    moved = np.hypot(settled[:, 0] - pose.x, settled[:, 1] - pose.y) > exclude_m
    turned = np.abs(np.angle(np.exp(1j * (settled[:, 2] - pose.theta)))) > exclude_rad
    away = np.flatnonzero(moved | turned)
    if len(away) == 0:
        return pose, 0.0
    k = away[np.argmax(settled_counts[away])]
    p = settled[k]
    return Pose2(float(p[0]), float(p[1]), float(p[2])), settled_counts[k] / max(base, 1)


def _pinned_relation(
    a: RoomModel,
    b: RoomModel,
    a_from_b: Pose2,
    *,
    radius_m: float,
    rival_z: float,
    same_pose_m: float,
    same_pose_rad: float,
) -> bool:
    """Whether models ``a`` and ``b`` fit each other at ``a_from_b``, and only there.

    Two fits of the data to different rooms that agree in the data frame are the same place
    only if the rooms themselves are tied by that transform: the best fit of ``b``'s points
    into ``a`` is ``a_from_b`` (within ``same_pose_m`` / ``same_pose_rad``) and no other
    distinct fit is statistically as good (``rival_z`` standard errors). A corridor seen
    from both ends agrees with itself turned round, but its two fits tie: not pinned.
    """
    b_cells = occupied_cells(b.points_xy, cell_size_m=a.cell_size_m)
    # a model's points usually are their own cells: then its cached lines are the data's
    same = b.cell_size_m == a.cell_size_m and np.array_equal(b_cells, b.points_xy)
    fits = match_hypotheses(
        a,
        b_cells,
        radius_m=radius_m,
        data_lines=align.model_lines(b) if same else None,
        data_are_cells=True,
    )
    if not fits:
        return False
    fits = tuple(sorted(fits, key=lambda m: -m.matched_fraction))
    top = fits[0]
    dt, dr = top.pose.distance_to(a_from_b)
    if dt > same_pose_m or dr > same_pose_rad:
        return False
    share = top.matched_fraction
    margin = rival_z * math.sqrt(max(share * (1.0 - share), 0.01) / max(top.data_points, 1))
    return all(
        m.matched_fraction < share - margin
        or (
            m.pose.distance_to(top.pose)[0] <= same_pose_m
            and m.pose.distance_to(top.pose)[1] <= same_pose_rad
        )
        for m in fits[1:]
    )


def _judge(
    hyps: list[_Hypothesis],
    models: Mapping[int, RoomModel],
    data: FloatArray,
    config: RecognitionConfig,
    look_alikes: Mapping[int, Sequence[LookAlike]] | None = None,
    room_map: RoomMap | None = None,
) -> Decision:
    """Steps 3 to 6 of :func:`decide` on the collected fits."""
    if not hyps:
        return Decision("unrecognized", None, None)
    hyps.sort(key=lambda h: (-h.match.matched_fraction, -h.match.matched_points, h.match.variance))
    best_per_room: dict[int, Match] = {}
    for h in hyps:
        best_per_room.setdefault(h.room_id, h.match)
    ranked = tuple(Candidate(rid, m) for rid, m in best_per_room.items())
    fits = tuple(Candidate(h.room_id, h.match) for h in hyps)

    # 3. the memo's rule
    best = hyps[0]
    if best.match.matched_fraction < config.threshold:
        return Decision("unrecognized", None, None, ranked, fits=fits)

    # 4. is it pinned down? 5. is it told apart from its known look-alikes? 6. and places?
    rivals, same = _rivals(hyps, models=models, data=data, config=config, room_map=room_map)
    if not rivals and look_alikes:
        alikes = look_alikes.get(best.room_id, ())
        rivals = _look_alike_rivals(best, alikes, models, data, config, room_map)
    if not rivals and look_alikes and room_map is not None:
        rivals = _look_alike_places(hyps, look_alikes, len(data), config, room_map)
    if rivals:
        # where the hypotheses predict different features, anywhere in the models, mapped
        # into the data frame (the robot may have to move to look)
        mine = best.match.pose.inverse().apply(models[best.room_id].points_xy)
        places = np.concatenate(
            [
                differences(
                    mine,
                    r.match.pose.inverse().apply(models[r.room_id].points_xy),
                    config.radius_m,
                )
                for r in rivals
            ]
        )
        return Decision("ambiguous", best.room_id, best.match, ranked, places, fits)
    return Decision("recognized", best.room_id, best.match, ranked, fits=fits, same_place=same)


def _same_place_bars(config: RecognitionConfig, share: float, n_cells: int) -> tuple[float, float]:
    """The least overlap and view agreement of two models of one place, for fits of the data
    that reach ``share`` of its ``n_cells`` cells (the weaker of the two fits).

    Two views of one place, each seen with the data's own noise, cannot be asked to agree
    better than the data agrees with either of them: the duplicate finder's bars
    (``threshold``, ``same_place_view_agreement``) are each capped by ``share`` less
    ``rival_z`` standard errors (``sqrt(p (1 - p) / N)``, the margin of the rival test). Dense
    laser views (shares near 1 over 100-200 cells) keep the fixed bars; sparse noisy views
    (stereo: shares 0.7-0.8 over 60-110 cells) get bars they can meet.
    """
    margin = config.rival_z * math.sqrt(max(share * (1.0 - share), 0.01) / max(n_cells, 1))
    bar = share - margin
    return min(config.threshold, bar), min(config.same_place_view_agreement, bar)


def _same_place(
    best: _Hypothesis,
    h: _Hypothesis,
    models: Mapping[int, RoomModel],
    config: RecognitionConfig,
    n_cells: int | None = None,
) -> SamePlace | None:
    """Whether the fit ``h`` of another room is the place of ``best``: the two models agree
    in the data frame and are pinned to each other there, or pass the duplicate finder's
    test at the transform the two fits imply, with its bars scaled to the ``n_cells`` data
    cells of the fits (:func:`_same_place_bars`; the fixed bars without). The pair (for the
    merge job) if so."""
    a, b = models[best.room_id], models[h.room_id]
    a_from_b = best.match.pose @ h.match.pose.inverse()
    if _agreement(h.view_xy, best.view_xy, config.radius_m) >= config.same_place_agreement and (
        _pinned_relation(
            a,
            b,
            a_from_b,
            radius_m=config.radius_m,
            rival_z=config.rival_z,
            same_pose_m=config.same_pose_m,
            same_pose_rad=config.same_pose_rad,
        )
    ):
        return SamePlace(best.room_id, h.room_id, a_from_b)
    bar_overlap, bar_view = config.threshold, config.same_place_view_agreement
    if n_cells is not None:
        # the bars from the data's agreement with h over all of it, as the overlap is taken
        share = h.match.matched_fraction if h.match.memo_fraction is None else h.match.memo_fraction
        bar_overlap, bar_view = _same_place_bars(config, share, n_cells)
    refined = same_place_at(
        a,
        b,
        a_from_b,
        threshold=bar_overlap,
        min_view_agreement=bar_view,
        radius_m=config.radius_m,
    )
    return None if refined is None else SamePlace(best.room_id, h.room_id, refined)


def _rivals(
    hyps: list[_Hypothesis],
    *,
    models: Mapping[int, RoomModel],
    data: FloatArray,
    config: RecognitionConfig,
    room_map: RoomMap | None = None,
) -> tuple[list[_Hypothesis], tuple[SamePlace, ...]]:
    """Step 4 of :func:`decide`: the fits as good as the best one, ``hyps[0]`` (``hyps``
    sorted best first), that are not the same place, and the best fit slid along a corridor
    when it scores nearly as well; with the other rooms' fits found to be the same place. For
    two rooms ``room_map`` relates, the map says whether a fit is the winner's place."""
    best = hyps[0]
    rivals = []
    same: dict[int, SamePlace] = {}
    share = best.match.matched_fraction
    margin = config.rival_z * math.sqrt(max(share * (1.0 - share), 0.01) / len(data))
    for h in hyps[1:]:
        if h.match.matched_fraction < share - margin:
            break
        if h.room_id == best.room_id:
            dt, dr = h.match.pose.distance_to(best.match.pose)
            if dt <= config.same_pose_m and dr <= config.same_pose_rad:
                continue
        elif room_map is not None and room_map.related(best.room_id, h.room_id):
            if _one_place(room_map, best, h, config):  # the map says: the winner's place
                a_from_b = best.match.pose @ h.match.pose.inverse()
                same.setdefault(h.room_id, SamePlace(best.room_id, h.room_id, a_from_b))
                continue
        elif (pair := _same_place(best, h, models, config, len(data))) is not None:
            same.setdefault(h.room_id, pair)
            continue
        rivals.append(h)
    slid, ratio = _slide_rival(
        models[best.room_id],
        data,
        best.match.pose,
        radius_m=config.radius_m,
        exclude_m=config.same_pose_m,
        exclude_rad=config.same_pose_rad,
    )
    slid_share = best.match.matched_fraction * ratio
    if best.match.comparable_points is not None and ratio > 0.0:
        slid_share = _viewpoint_share_at(
            models[best.room_id], slid, data, config.radius_m, slid_share
        )
    if slid_share >= config.slide_ratio * best.match.matched_fraction:
        slid_match = Match(slid, slid_share, 0, len(data), math.nan)
        rivals.append(_Hypothesis(best.room_id, slid_match, np.empty((0, 2))))
    return rivals, tuple(same.values())


def _viewpoint_share_at(
    model: RoomModel, pose: Pose2, data: FloatArray, radius_m: float, otherwise: float
) -> float:
    """The viewpoint-aware share (:func:`viewpoint_scored`) of the data at ``pose`` in the
    model; ``otherwise`` when too little is comparable there for it. The slid fit of step 4
    is scored as the winner's fit was: a share over what each side could have seen."""
    lookup = fit.model_lookup(model)
    q = fit.fit_quality(lookup, data, pose, radius_m=radius_m)
    scored = viewpoint_scored(model, _to_match(q, pose), data, radius_m=radius_m)
    return scored.matched_fraction if scored.comparable_points is not None else otherwise


def _look_alike_rivals(
    best: _Hypothesis,
    look_alikes: Sequence[LookAlike],
    models: Mapping[int, RoomModel],
    data: FloatArray,
    config: RecognitionConfig,
    room_map: RoomMap | None = None,
) -> list[_Hypothesis]:
    """Step 5 of :func:`decide`: the known look-alikes of the winner the data cannot tell
    from it.

    Each look-alike puts the data at the winner's pose carried into its own frame, settled
    by least squares (one settled back onto the winner's own fit, or onto its place by the
    same-place test of step 4, or by ``room_map`` for two rooms it relates, is no
    alternative). Of the data cells one fit matches and the
    other does not (the discriminating places the data saw), the winner's must outnumber the
    look-alike's by ``rival_z`` standard errors of a sign test (``n_win - n_other >= z
    sqrt(n_win + n_other)``); a look-alike that is not told apart, and that fits the data
    above the threshold itself, is a rival.
    """
    win_model = models[best.room_id]
    win_hit = cells_hit(win_model, best.match.pose, data, config.radius_m)
    out = []
    for alike in look_alikes:
        other = models.get(alike.room_id)
        if other is None or len(other) < 3:
            continue
        start = alike.room_from_other.inverse() @ best.match.pose
        lookup = fit.model_lookup(other)
        pose = fit.polish_pose(lookup, data, start, radius_m=config.radius_m)
        if alike.room_id == best.room_id and pose.within(
            best.match.pose, config.same_pose_m, config.same_pose_rad
        ):
            continue  # settled back onto the winner's own fit
        if told_apart(win_hit, cells_hit(other, pose, data, config.radius_m), config.rival_z):
            continue
        q = fit.fit_quality(lookup, data, pose, radius_m=config.radius_m)
        if q.matched_fraction < config.threshold:
            continue  # not a recognition by the memo's rule: no alternative
        view = _predicted_view(other, pose, data, 2 * win_model.cell_size_m)
        h = _Hypothesis(alike.room_id, _to_match(q, pose), view)
        if alike.room_id != best.room_id and _settled_onto(best, h, models, config, room_map):
            continue  # the data settled it onto the winner's place (the record was a slide)
        out.append(h)
    return out


def _one_place(
    room_map: RoomMap, a: _Hypothesis, b: _Hypothesis, config: RecognitionConfig
) -> bool:
    """Whether the map puts the data of fits ``a`` and ``b`` (of rooms it relates) at one place."""
    return room_map.one_place(
        a.room_id, a.match.pose, b.room_id, b.match.pose, config.same_pose_m, config.same_pose_rad
    )


def _settled_onto(
    best: _Hypothesis,
    h: _Hypothesis,
    models: Mapping[int, RoomModel],
    config: RecognitionConfig,
    room_map: RoomMap | None,
) -> bool:
    """Whether the fit ``h`` of another room is the winner's place: the map's word for two rooms
    it relates, else the same-place test of step 4."""
    if room_map is not None and room_map.related(best.room_id, h.room_id):
        return _one_place(room_map, best, h, config)
    return _same_place(best, h, models, config) is not None


def _look_alike_places(
    hyps: list[_Hypothesis],
    look_alikes: Mapping[int, Sequence[LookAlike]],
    n_cells: int,
    config: RecognitionConfig,
    room_map: RoomMap,
) -> list[_Hypothesis]:
    """Step 6 of :func:`decide`: the places of the map known to look like the winner's that the
    data fits about as well.

    The map groups the fits (``hyps``, best first) by the place they put the data at. A place
    other than the winner's with a fit above ``threshold`` looks like it when a known look-alike
    (``look_alikes``) sharing ``threshold`` of the smaller view's points (one view would be
    recognized in the other place by the memo's rule; a lesser record is left to step 5's sign
    test) relates a room of the winner's place to a room of that place at the transform their
    fits imply (within twice ``same_pose_m`` / ``same_pose_rad``: each fit within that of its
    optimum). Both shares are then estimates of how well the data fits one
    of two places known to look alike: the winner's must exceed the other's by ``rival_z``
    standard errors of the difference (``sqrt(p (1 - p) / N + q (1 - q) / N)``), not only of
    its own share as the plain margin of step 4 asks of a place nothing is known about.
    """
    best = hyps[0]
    share = best.match.matched_fraction
    mine = [h for h in hyps if _at(room_map, best, h, config)]
    out = []
    for h in hyps:
        other = h.match.matched_fraction
        if other < config.threshold:
            break
        if not room_map.related(best.room_id, h.room_id) or _at(room_map, best, h, config):
            continue
        spread = max(share * (1.0 - share), 0.01) + max(other * (1.0 - other), 0.01)
        if share - other >= config.rival_z * math.sqrt(spread / max(n_cells, 1)):
            continue  # told apart
        place = [g for g in hyps if _at(room_map, h, g, config)]
        if _alike(mine, place, look_alikes, config):
            out.append(h)
            break
    return out


def _at(room_map: RoomMap, ref: _Hypothesis, h: _Hypothesis, config: RecognitionConfig) -> bool:
    """Whether fit ``h`` puts the data at the place of the map where ``ref`` puts it."""
    if h.room_id == ref.room_id:
        return h.match.pose.within(ref.match.pose, config.same_pose_m, config.same_pose_rad)
    return room_map.related(ref.room_id, h.room_id) and _one_place(room_map, ref, h, config)


def _alike(
    mine: Sequence[_Hypothesis],
    place: Sequence[_Hypothesis],
    look_alikes: Mapping[int, Sequence[LookAlike]],
    config: RecognitionConfig,
) -> bool:
    """Whether a known look-alike that shares ``threshold`` of the smaller view's points (one
    view would be recognized in the other place by the memo's rule) relates a fit in ``mine``
    to one in ``place`` at the transform the two fits imply (within twice ``same_pose_m`` /
    ``same_pose_rad``)."""
    rooms = {g.room_id for g in place}
    for a in mine:
        for alike in look_alikes.get(a.room_id, ()):
            if alike.room_id not in rooms or alike.overlap < config.threshold:
                continue
            for b in place:
                implied = a.match.pose @ b.match.pose.inverse()
                if b.room_id == alike.room_id and alike.room_from_other.within(
                    implied, 2.0 * config.same_pose_m, 2.0 * config.same_pose_rad
                ):
                    return True
    return False


def cells_hit(model: RoomModel, pose: Pose2, data: FloatArray, radius_m: float) -> np.ndarray:
    """Which data cells have a point of ``model`` within ``radius_m`` at ``pose``."""
    return _matched(pose.apply(data), model.points_xy, radius_m)


def told_apart(win_hit: np.ndarray, other_hit: np.ndarray, rival_z: float) -> bool:
    """The sign test of step 5: of the data cells one fit matches and the other does not
    (``cells_hit`` of each), the winner's outnumber the other's by ``rival_z`` standard
    errors (``n_win - n_other >= z sqrt(n_win + n_other)``)."""
    n_win = int(np.count_nonzero(win_hit & ~other_hit))
    n_other = int(np.count_nonzero(other_hit & ~win_hit))
    return n_win > n_other and n_win - n_other >= rival_z * math.sqrt(n_win + n_other)
