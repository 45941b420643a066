"""``roomrec eval paper``: the memo's two-room experiment, replayed on simulated rooms.

Memo 1186, Section 4: 11 data sets from room 914 and 6 from room 913 (two rooms of
similar dimensions, chosen to make recognition hard), each taken from a random
position; each data set in turn is the data and the other 16 are the models (each
data set is its own unit-weight model); threshold 70 % of data points matched. The
memo reports 10 % false negatives and no false positives, and no recognition error
against data from a third room of another size. Here the rooms are simulated
(``roomrec_core.sim``), new rooms for every trial, and the decision is
``roomrec_core.decide``.

Scoring. A recognition is correct when it names a model of the data's own room and
its pose is within ``max_pose_error_m`` / ``max_pose_error_rad`` of the true
transform. A false positive is a recognition of another room's model, or of the
right room with a wrong pose. A false negative is no recognition (unrecognized or
ambiguous) although a model of the same room was among the candidates (always the
case here). Rates are over all data sets tested.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.model import RoomModel
from roomrec_core.recognize import Decision, decide
from roomrec_core.sim import SimRoom, make_room, random_pose_in, scan

DecideFn = Callable[[Mapping[int, RoomModel], FloatArray, float], Decision]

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
        Recognized as a model of the same room, with the right pose.
    false_negatives : int
        Not recognized (unrecognized or ambiguous) although the room had a model.
    wrong_room, wrong_pose : int
        Recognized as another room's model; or the right room with a pose off by more
        than the limits. Both are false positives.
    ambiguous : int
        Answered ``ambiguous`` (counted among the false negatives too).
    pose_errors_m, pose_errors_rad : tuple of float
        Pose errors of every recognition of the right room (correct or wrong pose).
    """

    queries: int = 0
    correct: int = 0
    false_negatives: int = 0
    wrong_room: int = 0
    wrong_pose: int = 0
    ambiguous: int = 0
    pose_errors_m: tuple[float, ...] = ()
    pose_errors_rad: tuple[float, ...] = ()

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
        )


@dataclass(frozen=True)
class PaperResult:
    """The experiment's outcome.

    Attributes
    ----------
    similar : tuple of Tally
        Per trial: the 11 + 6 data sets of the two similar rooms, each against the
        other 16.
    third : tuple of Tally
        Per trial: each data set of the third room (another size) against the 17
        models of the similar rooms and the third room's other data sets.
    threshold : float
        The recognition threshold (share of data points matched).
    seed : int
        The seed the rooms and scans were drawn from.
    """

    similar: tuple[Tally, ...]
    third: tuple[Tally, ...]
    threshold: float
    seed: int

    @property
    def trials(self) -> int:
        return len(self.similar)

    @property
    def similar_total(self) -> Tally:
        return sum(self.similar, Tally())

    @property
    def third_total(self) -> Tally:
        return sum(self.third, Tally())


@dataclass(frozen=True)
class PaperSetup:
    """The rooms and data sets of the experiment (the memo's numbers by default).

    Sizes in metres; the memo's rooms 914 and 913 have similar dimensions, the third
    room another size and shape.
    """

    n_first: int = 11
    n_second: int = 6
    n_third: int = 6
    first_size_m: tuple[float, float] = (7.3, 5.8)
    second_size_m: tuple[float, float] = (6.8, 6.2)
    third_size_m: tuple[float, float] = (9.5, 6.5)
    max_pose_error_m: float = 0.5
    max_pose_error_rad: float = math.radians(5.0)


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


def _judge(
    decision: Decision,
    own_room: str,
    room_of: Mapping[int, str],
    pose_of: Mapping[int, Pose2],
    data_pose: Pose2,
    setup: PaperSetup,
) -> Tally:
    """Score one decision (one data set against its candidates)."""
    has_own_model = own_room in room_of.values()
    if decision.outcome != "recognized" or decision.room_id is None or decision.match is None:
        ambiguous = int(decision.outcome == "ambiguous")
        return Tally(queries=1, false_negatives=int(has_own_model), ambiguous=ambiguous)
    model_id = decision.room_id
    if room_of[model_id] != own_room:
        return Tally(queries=1, wrong_room=1)
    # The true transform: the data's scan frame in the model's (room) frame.
    truth = pose_of[model_id].inverse() @ data_pose
    err_m, err_rad = decision.match.pose.distance_to(truth)
    ok = err_m <= setup.max_pose_error_m and err_rad <= setup.max_pose_error_rad
    return Tally(
        queries=1,
        correct=int(ok),
        wrong_pose=int(not ok),
        pose_errors_m=(err_m,),
        pose_errors_rad=(err_rad,),
    )


def run_trial(
    rng: np.random.Generator,
    *,
    threshold: float = 0.7,
    setup: PaperSetup = DEFAULT_SETUP,
    decide_fn: DecideFn = decide,
) -> tuple[Tally, Tally]:
    """One trial: new rooms, new data sets; returns the (similar rooms, third room) tallies."""
    first, second, third = _rooms(rng, setup)
    labels: list[str] = []
    poses: list[Pose2] = []
    scans: list[FloatArray] = []
    for room, n in ((first, setup.n_first), (second, setup.n_second), (third, setup.n_third)):
        for _ in range(n):
            pose = random_pose_in(room, rng)
            labels.append(room.name)
            poses.append(pose)
            scans.append(scan(room, pose, rng))
    models = {i: RoomModel.from_points(s) for i, s in enumerate(scans)}
    n_similar = setup.n_first + setup.n_second
    similar_ids = range(n_similar)
    third_ids = range(n_similar, len(scans))

    similar = Tally()
    for i in similar_ids:
        cands = {j: models[j] for j in similar_ids if j != i}
        decision = decide_fn(cands, scans[i], threshold)
        room_of = {j: labels[j] for j in cands}
        similar += _judge(decision, labels[i], room_of, dict(enumerate(poses)), poses[i], setup)
    third_tally = Tally()
    for i in third_ids:
        cands = {j: models[j] for j in range(len(scans)) if j != i}
        decision = decide_fn(cands, scans[i], threshold)
        room_of = {j: labels[j] for j in cands}
        third_tally += _judge(decision, labels[i], room_of, dict(enumerate(poses)), poses[i], setup)
    return similar, third_tally


def run_paper_experiment(
    *,
    trials: int = 5,
    seed: int = 0,
    threshold: float = 0.7,
    setup: PaperSetup = DEFAULT_SETUP,
    decide_fn: DecideFn = decide,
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
    """
    if trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold is a share of data points in (0, 1], got {threshold}")
    similar: list[Tally] = []
    third: list[Tally] = []
    for t in range(trials):
        rng = np.random.default_rng([seed, t])
        s, th = run_trial(rng, threshold=threshold, setup=setup, decide_fn=decide_fn)
        similar.append(s)
        third.append(th)
    return PaperResult(tuple(similar), tuple(third), threshold, seed)


def _pct(x: float) -> str:
    return f"{100.0 * x:5.1f} %"


def format_table(result: PaperResult) -> str:
    """The memo's numbers beside ours, per trial and in total."""
    lines = [
        f"Memo 1186 experiment on simulated rooms: {result.trials} trials, seed {result.seed}, "
        f"threshold {result.threshold:.2f}",
        "",
        f"{'':28} {'data sets':>9} {'correct':>7} {'false neg.':>10} {'false pos.':>10} "
        f"{'wrong room':>10} {'wrong pose':>10} {'ambiguous':>9}",
    ]

    def row(name: str, t: Tally) -> str:
        return (
            f"{name:28} {t.queries:9d} {t.correct:7d} {_pct(t.false_negative_rate):>10} "
            f"{_pct(t.false_positive_rate):>10} {t.wrong_room:10d} {t.wrong_pose:10d} "
            f"{t.ambiguous:9d}"
        )

    for i, (s, th) in enumerate(zip(result.similar, result.third, strict=True)):
        lines.append(row(f"trial {i}: rooms 914 + 913", s))
        lines.append(row(f"trial {i}: third room", th))
    lines.append(row("all: rooms 914 + 913", result.similar_total))
    lines.append(row("all: third room", result.third_total))
    lines.append(
        f"{'memo (real rooms 914 + 913)':28} {17:9d} {'':>7} "
        f"{_pct(MEMO_FALSE_NEGATIVE_RATE):>10} {_pct(MEMO_FALSE_POSITIVE_RATE):>10}"
    )
    total = result.similar_total + result.third_total
    if total.pose_errors_m:
        err_m = np.asarray(total.pose_errors_m)
        err_deg = np.degrees(np.asarray(total.pose_errors_rad))
        lines += [
            "",
            f"pose error of recognitions of the right room ({len(err_m)}): "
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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = run_paper_experiment(trials=args.trials, seed=args.seed, threshold=args.threshold)
    print(format_table(result))
    total = result.similar_total + result.third_total
    return 0 if total.false_positives == 0 else 1
