"""The Carmen reader and the lost-mode evaluation on the four real buildings (slow)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from roomrec_core.datasets.carmen import (
    BEAM_CONVENTIONS,
    load_station_views,
    map_sharpness,
    read_scans,
)
from roomrec_eval.carmen import evaluate

LOGS = ("intel", "aces", "csail", "freiburg-101")


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)
def test_the_chosen_beam_convention_gives_the_sharpest_map(
    carmen_log: Callable[[str], Path], name: str
) -> None:
    scans = read_scans(carmen_log(name))
    scores = {c: map_sharpness(scans, convention=c) for c in BEAM_CONVENTIONS}
    assert min(scores, key=scores.__getitem__) == "fixed_step"


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)
def test_station_views_are_frames_of_the_true_poses(
    carmen_log: Callable[[str], Path], name: str
) -> None:
    views = load_station_views(carmen_log(name))
    assert len(views) > 50
    cells = np.array([len(v.points_xy) for v in views])
    assert 80 <= np.median(cells) <= 250  # ~110-210 cells on the four buildings
    # consecutive stations are about 2 m apart along the trajectory
    steps = [
        np.hypot(
            b.world_from_scan.x - a.world_from_scan.x, b.world_from_scan.y - a.world_from_scan.y
        )
        for a, b in zip(views, views[1:], strict=False)
    ]
    assert np.median(steps) == pytest.approx(2.0, abs=0.6)
    assert all(np.hypot(*v.points_xy.T).max() <= 16.0 + 0.31 for v in views)


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)  # 4 s (freiburg-101) to 25 s (intel) each
def test_lost_mode_makes_no_false_recognition_and_finds_half(
    carmen_log: Callable[[str], Path], name: str
) -> None:
    report = evaluate(carmen_log(name))
    assert report.false_recognitions == 0
    assert report.with_true_match > 0
    assert report.recall >= 0.5
