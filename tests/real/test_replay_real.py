"""A robot living in a real building: every view of a log through the daemon's API (slow).

The targets of issue 9 on the four real logs: no wrong recognition, no false merge, and at
least 90 % of the scans whose place is already in the map recognized right; after a kidnap
(every 25 scans, 20 m or more along the log, hint null, no odometry) the robot is recognized
right again within 5 scans in at least 90 % of the kidnaps.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from roomrec_eval.replay import ReplayReport, replay

BUILDINGS = ["intel", "aces", "csail", "freiburg-101"]
RECALL = 0.9


def _check_recall(report: ReplayReport) -> None:
    assert report.recall >= RECALL, (report.recognized_in_map, report.in_map)


def _cases() -> list[object]:
    return [
        pytest.param(name, odometry, id=f"{name}-{'odometry' if odometry else 'views'}")
        for name in BUILDINGS
        for odometry in (False, True)
    ]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "odometry"), _cases())
def test_a_whole_log_is_recognized_and_never_wrong(
    carmen_log: Callable[[str], Path], name: str, odometry: bool
) -> None:
    report = replay(carmen_log(name), odometry=odometry)
    assert not report.wrong, [str(w) for w in report.wrong]
    assert report.false_merges == 0
    _check_recall(report)


@pytest.mark.slow
@pytest.mark.parametrize("name", BUILDINGS)
def test_a_kidnapped_robot_is_recognized_again(
    carmen_log: Callable[[str], Path], name: str
) -> None:
    # the hardest case only: no odometry at all
    report = replay(carmen_log(name), kidnap_every=25)
    assert not report.wrong, [str(w) for w in report.wrong]
    assert report.false_merges == 0
    assert report.kidnaps > 0
    assert report.recovered >= RECALL * report.kidnaps, (report.recovered, report.kidnaps)
    _check_recall(report)


@pytest.mark.slow
def test_a_robot_kidnapped_every_10_scans_is_never_recognized_wrong(
    carmen_log: Callable[[str], Path],
) -> None:
    # issue 9's sweep: a kidnap every 10 scans put intel's robot where one place, not in the
    # map yet, fitted its first view at 0.72 of 160 cells, 21 m from where it was
    report = replay(carmen_log("intel"), kidnap_every=10)
    assert not report.wrong, [str(w) for w in report.wrong]
    assert report.false_merges == 0
    assert report.recovered >= RECALL * report.kidnaps, (report.recovered, report.kidnaps)
    # issue 9's recall target is for a kidnap every 25 scans; here a larger share of the scans
    # are a lost robot's (measured 62 of 69, 0.899, with the rival rule's z): a regression guard
    assert report.recall >= 0.85, (report.recognized_in_map, report.in_map)
