"""``roomrec eval paper``: the memo's two-room experiment, replayed on simulated rooms.

Memo 1186, Section 4: 11 data sets from room 914 and 6 from room 913 (two rooms of
similar dimensions, chosen to make recognition hard), each taken from a random
position; each data set in turn is the data and the other 16 are the models (each
data set is its own unit-weight model); threshold 70 % of data points matched. The
memo reports 10 % false negatives and no false positives, and no recognition error
against data from a third room of another size. Here the rooms are simulated
(``roomrec_core.sim``), new rooms for every trial, and the decision is
``roomrec_core.decide``. Three groups of recognitions per trial:

- ``similar``: the memo's experiment, the 17 data sets of 914 and 913, each against the
  other 16;
- ``novel``: the memo's third-room test, each data set of the third room against the 17
  models of 914 and 913 (it must not be recognized: the robot is somewhere new);
- ``third_own`` (beyond the memo): each data set of the third room (an L-shaped room,
  whose views differ more) against the other data sets of all three rooms.

With ``weighted`` (memo, Section 8: "the error rates are even lower when using weighted
models that have been built up over time"), a fourth group: each data set of 914 and
913 against one weighted model per room, built as in the memo's Appendix from that
room's other data sets (the richest is the initial model; each next one is recognized
with ``match`` and, when it reaches the threshold, merged with ``merge_scan``; points
seen only once are then eliminated, as in the memo's Figure 12).

Scoring. A recognition is correct when it names a model of the data's own room and
its pose is within ``max_pose_error_m`` / ``max_pose_error_rad`` of the true
transform. A false positive is a recognition of another room's model, or of the
right room with a wrong pose. A false negative is no recognition (unrecognized or
ambiguous) although a model of the same room was among the candidates; for the
``novel`` group, where there is none, not recognizing is the right answer. Rates are
over the data sets of each group. The memo's own figures are per model-data pair, so
the table also gives the memo's rule per pair (each pair as if that model were the only
candidate).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import occupied_cells
from roomrec_core.model import RoomModel, merge_scan, prune
from roomrec_core.recognize import (
    DEFAULT_RECOGNITION,
    Decision,
    RecognitionConfig,
    decide,
    match,
    viewpoint_scored,
)
from roomrec_core.sim import SimRoom, make_room, random_pose_in, scan
from roomrec_eval.truth import MAX_ERROR_M, MAX_ERROR_RAD, error_is_wrong, pose_error

DecideFn = Callable[[Mapping[int, RoomModel], FloatArray, float], Decision]

# The scans' range error (roomrec_core.sim.scan): standard deviation
# ``range_noise_base_m + range_noise_m * max(r, 1 m)^2``. "gentle": 0.004 m at 1 m, 0.14 m at
# 6 m; "stereo": what a stereo matcher of the memo's kind gives, about 0.1 m near and 0.5 m
# at 6 m (as the memo's Room 914 data).
NOISE_MODELS: dict[str, dict[str, float]] = {
    "gentle": {"range_noise_m": 0.004, "range_noise_base_m": 0.0},
    "stereo": {"range_noise_m": 0.4 / 36.0, "range_noise_base_m": 0.1},
}

MEMO_FALSE_NEGATIVE_RATE = 0.10
MEMO_FALSE_POSITIVE_RATE = 0.0


@dataclass(frozen=True)
class Tally:
    """Outcomes over a set of recognitions (each data set against its candidate models).

    Attributes
    ----------
    queries : int
        Data sets tested.
    correct : int
        The right answer: recognized as a model of the same room with the right pose,
        or, when no model of its room was offered, not recognized.
    false_negatives : int
        Not recognized (unrecognized or ambiguous) although the room had a model.
    wrong_room, wrong_pose : int
        Recognized as another room's model; or the right room with a pose off by more
        than the limits. Both are false positives.
    ambiguous : int
        Answered ``ambiguous`` (counted among the false negatives too).
    pose_errors_m, pose_errors_rad : tuple of float
        Pose errors of every recognition of the right room (correct or wrong pose).
    pairs_same, pairs_same_accepted : int
        Model-data pairs of the same room offered to the decision, and how many were
        fitted at the right pose reaching the threshold (the memo's per-pair statistic,
        Section 8).
    pairs_other : int
        Pairs of different rooms offered.
    pairs_wrong_accepted : int
        Pairs fitted reaching the threshold with another room's model or at a wrong
        pose: what the memo's rule would accept were that model the only candidate.
    """

    queries: int = 0
    correct: int = 0
    false_negatives: int = 0
    wrong_room: int = 0
    wrong_pose: int = 0
    ambiguous: int = 0
    pose_errors_m: tuple[float, ...] = ()
    pose_errors_rad: tuple[float, ...] = ()
    pairs_same: int = 0
    pairs_same_accepted: int = 0
    pairs_other: int = 0
    pairs_wrong_accepted: int = 0

    @property
    def false_positives(self) -> int:
        return self.wrong_room + self.wrong_pose

    @property
    def false_negative_rate(self) -> float:
        return self.false_negatives / self.queries if self.queries else 0.0

    @property
    def false_positive_rate(self) -> float:
        return self.false_positives / self.queries if self.queries else 0.0

    def __add__(self, other: Tally) -> Tally:
        return Tally(
            self.queries + other.queries,
            self.correct + other.correct,
            self.false_negatives + other.false_negatives,
            self.wrong_room + other.wrong_room,
            self.wrong_pose + other.wrong_pose,
            self.ambiguous + other.ambiguous,
            self.pose_errors_m + other.pose_errors_m,
            self.pose_errors_rad + other.pose_errors_rad,
            self.pairs_same + other.pairs_same,
            self.pairs_same_accepted + other.pairs_same_accepted,
            self.pairs_other + other.pairs_other,
            self.pairs_wrong_accepted + other.pairs_wrong_accepted,
        )


@dataclass(frozen=True)
class PaperResult:
    """The experiment's outcome.

    Attributes
    ----------
    similar : tuple of Tally
        Per trial: the 11 + 6 data sets of the two similar rooms, each against the
        other 16 (the memo's experiment).
    novel : tuple of Tally
        Per trial: each data set of the third room (another size) against the 17
        models of the similar rooms only (the memo's third-room test).
    third_own : tuple of Tally
        Per trial: each data set of the third room against the 17 models and the third
        room's other data sets.
    weighted : tuple of Tally
        Per trial (empty unless asked for): each data set of 914 and 913 against one
        weighted model per room built from the room's other data sets.
    threshold : float
        The recognition threshold (share of data points matched).
    seed : int
        The seed the rooms and scans were drawn from.
    noise : str
        The scans' range error (a key of :data:`NOISE_MODELS`).
    viewpoints : bool
        Whether the models knew where their data sets were taken (viewpoint-aware shares).
    """

    similar: tuple[Tally, ...]
    novel: tuple[Tally, ...]
    third_own: tuple[Tally, ...]
    threshold: float
    seed: int
    weighted: tuple[Tally, ...] = ()
    noise: str = "gentle"
    viewpoints: bool = False

    @property
    def trials(self) -> int:
        return len(self.similar)

    @property
    def similar_total(self) -> Tally:
        return sum(self.similar, Tally())

    @property
    def novel_total(self) -> Tally:
        return sum(self.novel, Tally())

    @property
    def third_own_total(self) -> Tally:
        return sum(self.third_own, Tally())

    @property
    def weighted_total(self) -> Tally:
        return sum(self.weighted, Tally())

    @property
    def total(self) -> Tally:
        return self.similar_total + self.novel_total + self.third_own_total + self.weighted_total

    @property
    def pair_false_negative_rate(self) -> float:
        """Per model-data pair over the memo's tests (``similar`` and ``novel``)."""
        t = self.similar_total + self.novel_total
        return 1.0 - t.pairs_same_accepted / t.pairs_same if t.pairs_same else 0.0

    @property
    def pair_false_positive_rate(self) -> float:
        """Per model-data pair over the memo's tests (``similar`` and ``novel``)."""
        t = self.similar_total + self.novel_total
        n = t.pairs_same + t.pairs_other
        return t.pairs_wrong_accepted / n if n else 0.0


@dataclass(frozen=True)
class PaperSetup:
    """The rooms and data sets of the experiment (the memo's numbers by default).

    Sizes in metres; the memo's rooms 914 and 913 have similar dimensions, the third
    room another size and shape. The pose-error limits are the project's
    (:mod:`roomrec_eval.truth`) unless set here. ``weighted_min_weight``: the low-weight
    elimination of the weighted models (2: points seen only once are dropped).
    ``viewpoints``: the models know where their data sets were taken (each from one spot),
    and ``decide`` takes each fit's share over what either side could have seen
    (:func:`roomrec_core.recognize.viewpoint_scored`; the weighted models' merge gate too).
    ``None`` (the default): as the daemon does, which gives a stereo scan (turning in place
    at one spot) its viewpoint and a points scan none: on for ``stereo`` noise, off for
    ``gentle`` (see :attr:`knows_viewpoints`).
    ``noise``: the scans' range error, a key of :data:`NOISE_MODELS`.
    """

    n_first: int = 11
    n_second: int = 6
    n_third: int = 6
    first_size_m: tuple[float, float] = (7.3, 5.8)
    second_size_m: tuple[float, float] = (6.8, 6.2)
    third_size_m: tuple[float, float] = (9.5, 6.5)
    max_pose_error_m: float = MAX_ERROR_M
    max_pose_error_rad: float = MAX_ERROR_RAD
    weighted_min_weight: float = 2.0
    viewpoints: bool | None = None
    noise: str = "gentle"

    def __post_init__(self) -> None:
        if self.noise not in NOISE_MODELS:
            raise ValueError(f"noise must be one of {sorted(NOISE_MODELS)}, got {self.noise!r}")

    @property
    def knows_viewpoints(self) -> bool:
        """Whether the models know where their data sets were taken (``viewpoints``, or
        by default: stereo data sets do, as stereo scans do in the daemon)."""
        return self.noise == "stereo" if self.viewpoints is None else self.viewpoints


DEFAULT_SETUP = PaperSetup()


def _rooms(rng: np.random.Generator, setup: PaperSetup) -> tuple[SimRoom, SimRoom, SimRoom]:
    first = make_room(rng, width_m=setup.first_size_m[0], depth_m=setup.first_size_m[1], name="914")
    second = make_room(
        rng, width_m=setup.second_size_m[0], depth_m=setup.second_size_m[1], name="913"
    )
    third = make_room(
        rng, width_m=setup.third_size_m[0], depth_m=setup.third_size_m[1], shape="L", name="third"
    )
    return first, second, third


def _pose_check(
    model_id: int,
    pose: Pose2,
    pose_of: Mapping[int, Pose2],
    data_pose: Pose2,
    setup: PaperSetup,
) -> tuple[bool, float, float]:
    """Whether ``pose`` of the data in model ``model_id`` is right, and its error (m, rad)."""
    # The true transform: the data's scan frame in the model's (room) frame.
    truth = pose_of[model_id].inverse() @ data_pose
    err_m, err_rad = pose_error(pose, truth)
    wrong = error_is_wrong(
        err_m,
        err_rad,
        max_error_m=setup.max_pose_error_m,
        max_error_rad=setup.max_pose_error_rad,
    )
    return not wrong, err_m, err_rad


def _pairs(
    decision: Decision,
    own_room: str,
    room_of: Mapping[int, str],
    pose_of: Mapping[int, Pose2],
    data_pose: Pose2,
    setup: PaperSetup,
    threshold: float,
) -> Tally:
    """The memo's per-pair statistic of one decision: its pairs offered, and fitted right."""
    # Every (data, model) pair offered; a pair the decision did not fit is not accepted.
    same = sum(1 for room in room_of.values() if room == own_room)
    other = len(room_of) - same
    same_ok = wrong_ok = 0
    for cand in decision.candidates:
        if cand.match.matched_fraction < threshold:
            continue
        if room_of[cand.room_id] != own_room:
            wrong_ok += 1
        elif _pose_check(cand.room_id, cand.match.pose, pose_of, data_pose, setup)[0]:
            same_ok += 1
        else:
            wrong_ok += 1  # the right room at a wrong pose
    return Tally(
        pairs_same=same,
        pairs_same_accepted=same_ok,
        pairs_other=other,
        pairs_wrong_accepted=wrong_ok,
    )


def _judge(
    decision: Decision,
    own_room: str,
    room_of: Mapping[int, str],
    pose_of: Mapping[int, Pose2],
    data_pose: Pose2,
    setup: PaperSetup,
    threshold: float,
) -> Tally:
    """Score one decision (one data set against its candidates), and its fitted pairs."""
    pairs = _pairs(decision, own_room, room_of, pose_of, data_pose, setup, threshold)
    has_own_model = own_room in room_of.values()
    if decision.outcome != "recognized" or decision.room_id is None or decision.match is None:
        ambiguous = int(decision.outcome == "ambiguous")
        return pairs + Tally(
            queries=1,
            correct=int(not has_own_model),
            false_negatives=int(has_own_model),
            ambiguous=ambiguous,
        )
    model_id = decision.room_id
    if room_of[model_id] != own_room:
        return pairs + Tally(queries=1, wrong_room=1)
    ok, err_m, err_rad = _pose_check(model_id, decision.match.pose, pose_of, data_pose, setup)
    return pairs + Tally(
        queries=1,
        correct=int(ok),
        wrong_pose=int(not ok),
        pose_errors_m=(err_m,),
        pose_errors_rad=(err_rad,),
    )


@dataclass(frozen=True)
class _Trial:
    """The data sets of one trial (each also its own unit-weight model) and how to decide."""

    labels: list[str]
    poses: list[Pose2]
    scans: list[FloatArray]
    models: dict[int, RoomModel]
    threshold: float
    setup: PaperSetup
    decide_fn: DecideFn

    def run(self, data_ids: list[int], model_ids: list[int]) -> Tally:
        """Each data set of ``data_ids`` against the models of ``model_ids`` but its own."""
        pose_of = dict(enumerate(self.poses))
        tally = Tally()
        for i in data_ids:
            cands = {j: self.models[j] for j in model_ids if j != i}
            decision = self.decide_fn(cands, self.scans[i], self.threshold)
            room_of = {j: self.labels[j] for j in cands}
            tally += _judge(
                decision,
                self.labels[i],
                room_of,
                pose_of,
                self.poses[i],
                self.setup,
                self.threshold,
            )
        return tally

    def built(self, data_ids: list[int]) -> RoomModel:
        """A weighted model built from ``data_ids`` (the first is the initial model)."""
        # The memo's Appendix: one data set is the initial model (here the richest one),
        # each next one is recognized against the model so far and merged when it reaches
        # the threshold (data sets that did not, are tried again once the model has
        # grown); then the low-weight points (seen once) are eliminated (its Figure 12).
        model = self.models[data_ids[0]]
        pending = data_ids[1:]
        clock_s = 0.0
        while pending:
            left = []
            for j in pending:
                m = match(model, self.scans[j])
                if m is not None:
                    m = m.at_pose()  # merged at its pose: the share there decides
                if m is not None and self.setup.knows_viewpoints:
                    cells = occupied_cells(self.scans[j], cell_size_m=model.cell_size_m)
                    m = viewpoint_scored(model, m, cells, radius_m=DEFAULT_RECOGNITION.radius_m)
                if m is not None and m.matched_fraction >= self.threshold:
                    clock_s += 1.0
                    model = merge_scan(model, self.scans[j], m.pose, now_s=clock_s)
                else:
                    left.append(j)
            if len(left) == len(pending):
                break
            pending = left
        return prune(model, min_weight=self.setup.weighted_min_weight) if model.uses else model

    def run_weighted(self, similar_ids: list[int]) -> Tally:
        """Each data set of ``similar_ids`` against one model per room built from the others."""
        labels, models = self.labels, self.models
        tally = Tally()
        rooms = sorted({labels[j] for j in similar_ids})
        for i in similar_ids:
            members = [
                sorted(
                    (j for j in similar_ids if labels[j] == r and j != i),
                    key=lambda j: -len(models[j]),
                )
                for r in rooms
            ]
            cands = {r: self.built(ids) for r, ids in enumerate(members)}
            decision = self.decide_fn(cands, self.scans[i], self.threshold)
            room_of = dict(enumerate(rooms))
            origin_pose = {r: self.poses[ids[0]] for r, ids in enumerate(members)}
            tally += _judge(
                decision, labels[i], room_of, origin_pose, self.poses[i], self.setup, self.threshold
            )
        return tally


def _data_sets(
    rng: np.random.Generator, setup: PaperSetup
) -> tuple[list[str], list[Pose2], list[FloatArray]]:
    """New rooms, and the data sets taken in them: room labels, true poses, scans."""
    first, second, third = _rooms(rng, setup)
    labels: list[str] = []
    poses: list[Pose2] = []
    scans: list[FloatArray] = []
    for room, n in ((first, setup.n_first), (second, setup.n_second), (third, setup.n_third)):
        for _ in range(n):
            pose = random_pose_in(room, rng)
            labels.append(room.name)
            poses.append(pose)
            noise = NOISE_MODELS[setup.noise]
            scans.append(
                scan(
                    room,
                    pose,
                    rng,
                    range_noise_m=noise["range_noise_m"],
                    range_noise_base_m=noise["range_noise_base_m"],
                )
            )
    return labels, poses, scans


def run_trial(
    rng: np.random.Generator,
    *,
    threshold: float = 0.7,
    setup: PaperSetup = DEFAULT_SETUP,
    decide_fn: DecideFn = decide,
    weighted: bool = False,
) -> tuple[Tally, Tally, Tally, Tally]:
    """One trial, new rooms and data sets: the (similar, novel, third_own, weighted) tallies.

    The ``weighted`` tally is empty unless ``weighted`` is true.
    """
    labels, poses, scans = _data_sets(rng, setup)
    spot = (0.0, 0.0) if setup.knows_viewpoints else None
    models = {i: RoomModel.from_points(s, viewpoint_xy=spot) for i, s in enumerate(scans)}
    trial = _Trial(labels, poses, scans, models, threshold, setup, decide_fn)
    n_similar = setup.n_first + setup.n_second
    similar_ids = list(range(n_similar))
    every_id = list(range(len(scans)))
    third_ids = every_id[n_similar:]
    return (
        trial.run(similar_ids, similar_ids),
        trial.run(third_ids, similar_ids),
        trial.run(third_ids, every_id),
        trial.run_weighted(similar_ids) if weighted else Tally(),
    )


def run_paper_experiment(
    *,
    trials: int = 5,
    seed: int = 0,
    threshold: float = 0.7,
    setup: PaperSetup = DEFAULT_SETUP,
    decide_fn: DecideFn = decide,
    weighted: bool = False,
) -> PaperResult:
    """Replay the memo's experiment ``trials`` times on freshly simulated rooms.

    Parameters
    ----------
    trials : int
        Independent repetitions (new rooms and data sets each time).
    seed : int
        Seed of the random generator; the result is a function of it.
    threshold : float
        Recognition threshold: share of data points matched (the memo's 0.70).
    setup : PaperSetup
        Room sizes, numbers of data sets and pose-error limits.
    decide_fn : callable
        The decision rule ``(candidates, data_points_xy, threshold) -> Decision``;
        ``roomrec_core.decide`` by default.
    weighted : bool
        Also test against weighted models built up over time (slower).
    """
    if trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold is a share of data points in (0, 1], got {threshold}")
    tallies = [
        run_trial(
            np.random.default_rng([seed, t]),
            threshold=threshold,
            setup=setup,
            decide_fn=decide_fn,
            weighted=weighted,
        )
        for t in range(trials)
    ]
    similar, novel, third_own, built = (tuple(group) for group in zip(*tallies, strict=True))
    built_or_none = built if weighted else ()
    return PaperResult(
        similar,
        novel,
        third_own,
        threshold,
        seed,
        built_or_none,
        setup.noise,
        setup.knows_viewpoints,
    )


def _pct(x: float) -> str:
    return f"{100.0 * x:5.1f} %"


def _summary(name: str, t: Tally, fn: bool = True) -> str:
    """One line of the memo's table: a group's false-negative and false-positive rates."""
    fn_text = _pct(t.false_negative_rate) if fn else "-"
    return f"{f'{name} ({t.queries})':44} {fn_text:>15} {_pct(t.false_positive_rate):>15}"


def _row(name: str, t: Tally) -> str:
    """One line of the per-data-set table."""
    return (
        f"{name:28} {t.queries:9d} {t.correct:7d} {_pct(t.false_negative_rate):>10} "
        f"{_pct(t.false_positive_rate):>10} {t.wrong_room:10d} {t.wrong_pose:10d} "
        f"{t.ambiguous:9d}"
    )


def _memo_table(result: PaperResult) -> list[str]:
    """The memo's rates beside ours, per pair and per data set, and what they count."""
    memo_tests = result.similar_total + result.novel_total
    pair_fn, pair_fp = result.pair_false_negative_rate, result.pair_false_positive_rate
    n_pairs = memo_tests.pairs_same + memo_tests.pairs_other
    return [
        f"Memo 1186 experiment on simulated rooms: {result.trials} trials, seed {result.seed}, "
        f"threshold {result.threshold:.2f}, {result.noise} range noise, "
        + (
            "models know their viewpoints (shares over what each side could see)"
            if result.viewpoints
            else "the memo's share (over all the data)"
        ),
        "rooms 914 and 913 of similar size, 11 + 6 data sets each against the other 16; "
        "a third room of another size",
        "",
        f"{'':44} {'false negatives':>15} {'false positives':>15}",
        f"{'memo, real rooms (300+ model-data pairs)':44} "
        f"{_pct(MEMO_FALSE_NEGATIVE_RATE):>15} {_pct(MEMO_FALSE_POSITIVE_RATE):>15}",
        f"{f'per model-data pair, memo tests ({n_pairs})':44} {_pct(pair_fn):>15} "
        f"{_pct(pair_fp):>15}",
        _summary("decide(): 914 + 913 data sets", result.similar_total),
        _summary("decide(): third room vs 914/913", result.novel_total, fn=False),
        _summary("decide(): third room vs all", result.third_own_total),
        *(
            [_summary("decide(): 914 + 913 vs weighted models", result.weighted_total)]
            if result.weighted
            else []
        ),
        "",
        "Per pair: a same-room pair not fitted at the true pose reaching the threshold is a false "
        "negative; a pair",
        "fitted reaching it with another room's model or at a wrong pose is a false positive "
        "(as if that model",
        "were the only candidate; rate over all pairs).",
        "Per data set: decide() over all candidate models; false positive = wrong room or pose "
        "off by more than",
        "0.5 m / 5 deg; false negative = unrecognized or ambiguous while a model of the room was "
        "a candidate.",
    ]


def _data_set_table(result: PaperResult) -> list[str]:
    """The outcomes per data set, trial by trial and over all trials."""
    lines = [
        f"{'per data set':28} {'data sets':>9} {'correct':>7} {'false neg.':>10} "
        f"{'false pos.':>10} {'wrong room':>10} {'wrong pose':>10} {'ambiguous':>9}",
    ]
    groups = (result.similar, result.novel, result.third_own)
    for i, (s, nv, own) in enumerate(zip(*groups, strict=True)):
        lines.append(_row(f"trial {i}: 914 + 913", s))
        lines.append(_row(f"trial {i}: third vs 914/913", nv))
        lines.append(_row(f"trial {i}: third vs all", own))
    lines.append(_row("all: 914 + 913", result.similar_total))
    lines.append(_row("all: third vs 914/913", result.novel_total))
    lines.append(_row("all: third vs all", result.third_own_total))
    if result.weighted:
        lines.append(_row("all: 914 + 913 vs weighted", result.weighted_total))
    return lines


def format_table(result: PaperResult) -> str:
    """The memo's table (false negatives, false positives at the threshold) beside ours."""
    lines = [*_memo_table(result), "", *_data_set_table(result)]
    total = result.total
    if total.pose_errors_m:
        err_m = np.asarray(total.pose_errors_m)
        err_deg = np.degrees(np.asarray(total.pose_errors_rad))
        lines += [
            "",
            f"pose error of the recognitions of the right room ({len(err_m)}): "
            f"median {np.median(err_m):.3f} m / {np.median(err_deg):.2f} deg, "
            f"max {err_m.max():.3f} m / {err_deg.max():.2f} deg",
        ]
    return "\n".join(lines)


def add_parser(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "paper", help="replay the memo's experiment on simulated rooms"
    )
    p.add_argument("--trials", type=int, default=5, help="independent repetitions (default 5)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--threshold", type=float, default=0.7, help="share of data points matched (default 0.70)"
    )
    p.add_argument(
        "--noise",
        choices=sorted(NOISE_MODELS),
        default="gentle",
        help="the scans' range error: gentle (0.14 m at 6 m, the default) or stereo "
        "(0.1 m near, 0.5 m at 6 m, as the memo's data)",
    )
    p.add_argument(
        "--maximize-share",
        action="store_true",
        help="decide with match's share search (RecognitionConfig.maximize_share; off by "
        "default: see the README)",
    )
    p.add_argument(
        "--weighted",
        action="store_true",
        help="also test against weighted models built up over time (memo, Section 8; slower)",
    )
    p.add_argument(
        "--viewpoints",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="models know where their data sets were taken: shares over what each side saw "
        "(default: with --noise stereo, as the daemon's stereo scans; --no-viewpoints: the "
        "memo's share over all the data)",
    )
    p.set_defaults(func=run)


def _decide_maximizing(
    candidates: Mapping[int, RoomModel], data_points_xy: FloatArray, threshold: float
) -> Decision:
    """``decide`` with the share search of ``match`` on its fits."""
    config = RecognitionConfig(threshold=threshold, maximize_share=True)
    return decide(candidates, data_points_xy, config=config)


def run(args: argparse.Namespace) -> int:
    result = run_paper_experiment(
        trials=args.trials,
        seed=args.seed,
        threshold=args.threshold,
        setup=PaperSetup(viewpoints=args.viewpoints, noise=args.noise),
        decide_fn=_decide_maximizing if args.maximize_share else decide,
        weighted=args.weighted,
    )
    print(format_table(result))
    return 0 if result.total.false_positives == 0 else 1
