"""The duplicate-merge job on real buildings, one room per view to start with (slow)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from roomrec_eval.duplicates import evaluate


@pytest.mark.slow
# freiburg-101 takes 30 s. intel and csail (0 false of 196 and 136 merges) take 1.5 min each,
# and aces makes 2 false merges of 88 (README, Results): run `roomrec eval duplicates LOG`.
@pytest.mark.parametrize("name", ["freiburg-101"])
def test_merge_job_merges_revisited_places_and_never_falsely(
    carmen_log: Callable[[str], Path], name: str
) -> None:
    report = evaluate(carmen_log(name))
    assert report.false_merges == 0
    # most views of a building are revisits of a place another view covers
    assert report.rooms_after < 0.6 * report.rooms_before
    assert report.rounds[-1].merges == 0  # it ran to completion
