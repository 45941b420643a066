"""A robot living in a real building: every view of a log through the daemon's API (slow)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from roomrec_eval.replay import replay


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "csail",
        "freiburg-101",
        pytest.param(
            "aces",
            marks=pytest.mark.xfail(
                reason="known limit (README, Results): ACES is a cross of corridors round a "
                "hall that looks the same turned 180 degrees; the replay recognizes 8 of 79 "
                "views in the mirrored arm (5 of 75 with odometry: the rest are first fixes "
                "after a room change, which the odometry cannot check)",
                strict=False,
            ),
        ),
    ],
)  # intel: tests/e2e/test_carmen_api.py
@pytest.mark.parametrize("odometry", [False, True], ids=["views", "views+odometry"])
def test_no_recognition_of_a_whole_log_is_off_the_truth(
    carmen_log: Callable[[str], Path], name: str, odometry: bool
) -> None:
    report = replay(carmen_log(name), odometry=odometry)
    assert report.recognitions > 0.5 * sum(report.outcomes.values())
    assert not report.wrong, [str(w) for w in report.wrong]
    assert report.false_merges == 0
