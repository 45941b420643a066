"""The one definition of the truth (``roomrec_eval.truth``), and where the real logs are found."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from roomrec_core.datasets.carmen import load_station_views
from roomrec_core.geometry import Pose2
from roomrec_eval.truth import (
    MAX_ERROR_M,
    MAX_ERROR_RAD,
    coverage,
    error_is_wrong,
    is_wrong,
    pose_error,
)
from tests.conftest import COMMITTED_INTEL, carmen_log_path


def test_a_pose_is_wrong_past_half_a_metre_or_5_degrees() -> None:
    truth = Pose2(1.0, 2.0, 0.3)
    assert MAX_ERROR_M == 0.5 and MAX_ERROR_RAD == pytest.approx(math.radians(5.0))
    assert not is_wrong(truth, truth)
    assert not is_wrong(Pose2(1.49, 2.0, 0.3 + math.radians(4.9)), truth)
    assert is_wrong(Pose2(1.51, 2.0, 0.3), truth)
    assert is_wrong(Pose2(1.0, 2.0, 0.3 - math.radians(5.1)), truth)
    assert pose_error(Pose2(4.0, 6.0, 0.3), truth) == pytest.approx((5.0, 0.0))
    assert error_is_wrong(math.inf, 0.0)
    assert not error_is_wrong(0.9, 0.0, max_error_m=1.0)


@pytest.mark.slow
def test_a_view_covers_itself_and_not_a_view_far_away(intel_log: Path) -> None:
    views = load_station_views(intel_log)
    first = views[0]
    assert coverage(first, first) == 1.0
    far = max(
        views,
        key=lambda v: math.hypot(
            v.world_from_scan.x - first.world_from_scan.x,
            v.world_from_scan.y - first.world_from_scan.y,
        ),
    )
    assert coverage(first, far) < 0.2


def test_the_intel_log_falls_back_to_the_committed_copy(tmp_path: Path) -> None:
    assert COMMITTED_INTEL.is_file()
    assert carmen_log_path("intel", shared=tmp_path) == COMMITTED_INTEL
    assert carmen_log_path("aces", shared=tmp_path) is None
    (tmp_path / "aces-corrected.log.gz").write_bytes(b"")
    assert carmen_log_path("aces", shared=tmp_path) == tmp_path / "aces-corrected.log.gz"
