"""``roomrec eval paper``: the memo's experiment on simulated rooms meets the done-when numbers."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.model import RoomModel
from roomrec_core.recognize import Candidate, Decision, Match, decide
from roomrec_eval.paper import (
    PaperResult,
    PaperSetup,
    _data_sets,
    _pose_check,
    format_table,
    run_paper_experiment,
)

SMALL = PaperSetup(n_first=3, n_second=2, n_third=2)


def _fake_match(pose: Pose2, fraction: float) -> Match:
    return Match(pose, fraction, 10, 10, 0.01)


def test_scoring_counts_a_recognition_of_the_other_room_as_a_false_positive() -> None:
    def always_model_zero(
        candidates: Mapping[int, RoomModel], data: FloatArray, threshold: float
    ) -> Decision:
        first = min(candidates)
        m = _fake_match(Pose2(), 0.9)
        return Decision("recognized", first, m, (Candidate(first, m),))

    result = run_paper_experiment(trials=1, seed=3, setup=SMALL, decide_fn=always_model_zero)
    s = result.similar_total
    # Data sets 1, 2 (room "914") are given model 0 (its own room, but a wrong pose unless
    # the two random poses coincide); data sets 3, 4 ("913") are given model 0 of "914".
    assert s.queries == 5
    assert s.wrong_room == 2
    assert s.wrong_pose + s.correct == 3
    assert s.false_negatives == 0
    assert s.pairs_same == 3 * 2 + 2 * 1
    assert result.total.false_positives >= 2


def test_scoring_counts_no_recognition_as_a_false_negative() -> None:
    def never(candidates: Mapping[int, RoomModel], data: FloatArray, threshold: float) -> Decision:
        return Decision("ambiguous", None, None)

    result = run_paper_experiment(trials=2, seed=0, setup=SMALL, decide_fn=never)
    t = result.total
    # 5 data sets of 914/913 and 2 of the third room (twice: against 914/913, against all).
    assert t.queries == 2 * (5 + 2 + 2)
    assert t.ambiguous == t.queries
    assert t.false_negatives == 2 * (5 + 2)
    assert result.novel_total.correct == 2 * 2  # somewhere new: not recognizing it is right
    assert t.false_positives == 0
    assert result.pair_false_negative_rate == pytest.approx(1.0)
    assert "false negatives" in format_table(result)


@pytest.fixture(scope="module")
def five_trials() -> PaperResult:
    # The done-when of issue 2 is over 5 trials; seed 1, while the command defaults to seed 0.
    return run_paper_experiment(trials=5, seed=1, weighted=True)


@pytest.mark.slow
def test_memo_experiment_makes_no_false_recognition(five_trials: PaperResult) -> None:
    t = five_trials.total
    assert t.queries == 5 * (11 + 6 + 6 + 6 + 17)
    assert t.wrong_room == 0 and t.wrong_pose == 0
    # Somewhere new (the third room against 914/913 only) is never taken for a known room.
    assert five_trials.novel_total.correct == five_trials.novel_total.queries
    # Accepted recognitions have the right transform, well inside the 0.5 m / 5 deg limits.
    assert np.max(t.pose_errors_m) < 0.25
    assert np.degrees(np.max(t.pose_errors_rad)) < 2.0


@pytest.mark.slow
def test_memo_experiment_misses_at_most_5_percent(five_trials: PaperResult) -> None:
    assert five_trials.similar_total.false_negative_rate <= 0.05


@pytest.mark.slow
def test_weighted_models_built_over_time_miss_at_most_5_percent(five_trials: PaperResult) -> None:
    # The memo, Section 8: the error rates are even lower with weighted models.
    assert five_trials.weighted_total.false_negative_rate <= 0.05


def test_stereo_noise_makes_no_false_recognition() -> None:
    # `--noise stereo` (0.1 m near, 0.5 m at 6 m): misses many (see the README), never wrong
    result = run_paper_experiment(trials=1, seed=0, setup=PaperSetup(noise="stereo"))
    assert result.noise == "stereo"
    assert result.viewpoints  # stereo data sets are taken from one spot each, as in the daemon
    assert result.total.false_positives == 0
    assert result.similar_total.queries == 17


def test_stereo_data_sets_know_their_viewpoints_unless_told_not_to() -> None:
    assert PaperSetup(noise="stereo").knows_viewpoints
    assert not PaperSetup(noise="stereo", viewpoints=False).knows_viewpoints
    assert not PaperSetup().knows_viewpoints  # gentle noise: points scans, as the memo's share
    assert PaperSetup(viewpoints=True).knows_viewpoints


def test_an_unknown_noise_model_is_refused() -> None:
    with pytest.raises(ValueError, match="noise"):
        PaperSetup(noise="laser")


def test_noisy_views_of_one_place_agreeing_as_well_as_the_data_are_not_rivals() -> None:
    # Trial 0 of `eval paper --noise stereo`, data set 9 (room 914, 85 cells): its best fit
    # (0.79) and the next ones are other 914 data sets at the true pose; under the duplicate
    # finder's fixed bars (overlap 0.7, view agreement 0.8) model 6 (share 0.73; overlap
    # 0.66, view agreement 0.68-0.69) was a rival and the answer ambiguous. Two stereo views
    # agree about as well as the data agrees with them (0.73 less 2 standard errors over 85
    # cells: 0.63), so it is the same place.
    setup = PaperSetup(noise="stereo")
    labels, poses, scans = _data_sets(np.random.default_rng([0, 0]), setup)
    models = {j: RoomModel.from_points(s) for j, s in enumerate(scans[:17]) if j != 9}
    d = decide(models, scans[9])
    assert d.outcome == "recognized"
    assert d.room_id is not None and d.match is not None
    assert labels[d.room_id] == "914"
    assert _pose_check(d.room_id, d.match.pose, dict(enumerate(poses)), poses[9], setup)[0]
    assert 6 in {p.other_id for p in d.same_place}


def test_same_place_bars_come_from_the_share_over_all_the_data_when_it_is_viewpoint_aware() -> None:
    # The same data set with models that know their viewpoints (the default for stereo): the
    # fits' shares are over what each side could see (model 6: 0.76, its share over all the
    # data lower), and the same-place test's overlap is over all of the two models' points.
    # Bars taken from the viewpoint-aware share (0.67) made model 6 (overlap 0.66) a rival;
    # taken from the share over all the data, as the overlap is, it is the same place.
    setup = PaperSetup(noise="stereo")
    labels, poses, scans = _data_sets(np.random.default_rng([0, 0]), setup)
    spot = (0.0, 0.0)
    models = {
        j: RoomModel.from_points(s, viewpoint_xy=spot) for j, s in enumerate(scans[:17]) if j != 9
    }
    d = decide(models, scans[9])
    assert d.outcome == "recognized"
    assert d.room_id is not None and d.match is not None
    assert d.match.comparable_points is not None and d.match.memo_fraction is not None
    assert d.match.memo_fraction < d.match.matched_fraction
    assert labels[d.room_id] == "914"
    assert _pose_check(d.room_id, d.match.pose, dict(enumerate(poses)), poses[9], setup)[0]
    assert 6 in {p.other_id for p in d.same_place}
