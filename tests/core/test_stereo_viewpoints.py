"""Stereo from a second spot (issue 10 item 4): two 18-view stereo scans of one rendered room,
taken 1-2 m apart, are recognized with the viewpoint-aware share, and never as another room."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from roomrec_core.features import project_segments
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import occupied_cells
from roomrec_core.model import RoomModel
from roomrec_core.recognize import decide
from roomrec_core.sim import make_room
from roomrec_core.sim.render import default_camera, render_scan
from roomrec_core.sim.rooms import random_pose_in
from roomrec_core.stereo import extract_segments

pytestmark = pytest.mark.slow  # 40 rendered stereo scans: about a minute

WIDTH, HEIGHT = 320, 240
CAMERA = default_camera(width=WIDTH, height=HEIGHT)
SEEDS = range(100, 120)
MAX_ERROR_M, MAX_ERROR_RAD = 0.5, math.radians(5.0)


def _stereo_points(seed: int) -> tuple[Pose2, FloatArray, FloatArray]:
    """A furnished room, two spots 1-2 m apart in it: ``first_from_second`` and the
    groundplane points of an 18-view stereo scan from each (its own frame)."""
    rng = np.random.default_rng(seed)
    room = make_room(
        rng, width_m=float(rng.uniform(6.0, 9.0)), depth_m=float(rng.uniform(4.5, 7.0))
    )
    first = random_pose_in(room, rng)
    while True:
        second = random_pose_in(room, rng)
        if 1.0 <= math.hypot(second.x - first.x, second.y - first.y) <= 2.0:
            break
    scans = [
        project_segments(
            extract_segments(
                render_scan(room, pose, CAMERA, rng, n_views=18, width=WIDTH, height=HEIGHT),
                CAMERA,
            )
        )
        for pose in (first, second)
    ]
    return first.inverse() @ second, scans[0], scans[1]


@pytest.fixture(scope="module")
def pairs() -> list[tuple[Pose2, FloatArray, FloatArray]]:
    return [_stereo_points(seed) for seed in SEEDS]


def _alone_recognized(models: list[RoomModel], scans: list[FloatArray]) -> int:
    """How many scans ``decide`` recognizes with the one model beside each as the only room."""
    return sum(
        decide({2: m}, s).outcome == "recognized" for m, s in zip(models, scans, strict=True)
    )


def test_a_second_spot_is_recognized_and_never_as_another_room(
    pairs: list[tuple[Pose2, FloatArray, FloatArray]],
) -> None:
    right, false = 0, []
    for k, (first_from_second, first, second) in enumerate(pairs):
        model = RoomModel.from_points(first, viewpoint_xy=(0.0, 0.0))
        # another room: the next seed's, of a similar size and furnishing
        other = RoomModel.from_points(pairs[(k + 1) % len(pairs)][1], viewpoint_xy=(0.0, 0.0))
        d = decide({1: model, 2: other}, second)
        if d.outcome == "recognized":
            assert d.match is not None
            dist_m, angle_rad = d.match.pose.distance_to(first_from_second)
            if d.room_id == 1 and dist_m <= MAX_ERROR_M and angle_rad <= MAX_ERROR_RAD:
                right += 1
            else:
                false.append((k, d.room_id, dist_m))
    assert false == []
    assert right >= 0.95 * len(pairs)


def test_another_room_alone_is_recognized_no_more_often_than_by_the_memos_share(
    pairs: list[tuple[Pose2, FloatArray, FloatArray]],
) -> None:
    """The other room as the only candidate: a look-alike of similar size and furnishing. A
    stereo scan's few features make some pairs match at 0.70 whichever way they are counted
    (measured on these seeds: one of 20 with either share, not the same one); the
    viewpoint-aware share must not make it more frequent."""
    nxt = [pairs[(k + 1) % len(pairs)][1] for k in range(len(pairs))]
    seconds = [second for _, _, second in pairs]
    with_views = [RoomModel.from_points(p, viewpoint_xy=(0.0, 0.0)) for p in nxt]
    without = [RoomModel.from_points(p) for p in nxt]
    assert _alone_recognized(with_views, seconds) <= _alone_recognized(without, seconds)


def test_a_model_without_viewpoints_is_scored_over_all_the_data(
    pairs: list[tuple[Pose2, FloatArray, FloatArray]],
) -> None:
    """A room stored before viewpoints were kept is scored as before: the memo's share, the
    matched part of all the data's cells."""
    for _, first, second in pairs[:5]:
        legacy = RoomModel.from_points(first)
        d = decide({1: legacy}, second)
        assert d.match is not None and d.match.comparable_points is None
        cells = occupied_cells(second)
        dist, _ = cKDTree(legacy.points_xy).query(
            d.match.pose.apply(cells), distance_upper_bound=0.3
        )
        assert d.match.matched_fraction == pytest.approx(np.mean(np.isfinite(dist)))
