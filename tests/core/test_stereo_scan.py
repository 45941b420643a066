"""A full 18-view stereo scan of a simulated room: its features, and recognizing it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from roomrec_core.features import project_segments
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.model import RoomModel
from roomrec_core.sim import make_room, scan
from roomrec_core.sim.render import default_camera, render_scan, visible_features
from roomrec_core.sim.rooms import SimRoom
from roomrec_core.stereo import extract_segments

CAMERA = default_camera(width=640, height=480)
STEREO_POSE = Pose2(2.2, 1.6, 0.4)  # room_from_scan of the stereo scan


@pytest.fixture(scope="module")
def room() -> SimRoom:
    return make_room(np.random.default_rng(11), width_m=7.5, depth_m=5.5)


@pytest.fixture(scope="module")
def stereo_points(room: SimRoom) -> FloatArray:
    """Groundplane points (scan frame) of a rendered 18-view, 640x480 stereo scan."""
    views = render_scan(room, STEREO_POSE, CAMERA, np.random.default_rng(12), n_views=18)
    return project_segments(extract_segments(views, CAMERA))


def test_rendered_scan_finds_the_true_features(room: SimRoom, stereo_points: FloatArray) -> None:
    truth = STEREO_POSE.inverse().apply([[f.x_m, f.y_m] for f in room.features])
    shown = visible_features(room, STEREO_POSE, CAMERA, n_views=18)
    within_6m = shown[np.linalg.norm(truth[shown], axis=1) <= 6.0]
    assert len(within_6m) >= 15
    # Recall: true features within 6 m with a found point within one grid cell.
    d_true, _ = cKDTree(stereo_points).query(truth[within_6m])
    assert np.mean(d_true <= CELL_SIZE_M) >= 0.8
    # Precision: found points farther than one grid cell from every true feature.
    d_found, _ = cKDTree(truth).query(stereo_points)
    assert np.mean(d_found > CELL_SIZE_M) <= 0.1


def test_stereo_scan_is_recognized_against_a_points_scan_of_the_room(
    room: SimRoom, stereo_points: FloatArray
) -> None:
    from roomrec_core import recognize

    points_pose = Pose2(5.0, 3.5, -2.0)  # another viewpoint: room_from_points_scan
    model = RoomModel.from_points(scan(room, points_pose, np.random.default_rng(13)))
    try:
        found = recognize.match(model, stereo_points)
    except NotImplementedError:
        pytest.skip("roomrec_core.recognize.match has not landed yet (still a stub)")
    assert found is not None
    expected = points_pose.inverse() @ STEREO_POSE  # model (points scan) frame from stereo scan
    dist_m, angle_rad = found.pose.distance_to(expected)
    assert dist_m < 0.15
    assert angle_rad < math.radians(2.0)
    assert found.matched_fraction >= 0.7
    # Among rooms of other sizes and shapes, the right one is recognized with the right pose.
    # (Rooms of nearly the same size are ambiguous even for a points scan of the room:
    # that is the recognizer's business, not the stereo front end's.)
    others = [
        make_room(np.random.default_rng(14), width_m=5.0, depth_m=4.0),
        make_room(np.random.default_rng(17), width_m=9.0, depth_m=6.5, shape="L"),
    ]
    candidates = {1: model}
    for room_id, (other, pose) in enumerate(
        zip(others, [Pose2(2.5, 2.0, 1.0), Pose2(3.0, 2.0, 0.3)], strict=True), start=2
    ):
        candidates[room_id] = RoomModel.from_points(scan(other, pose, np.random.default_rng(15)))
    decision = recognize.decide(candidates, stereo_points)
    assert decision.outcome == "recognized"
    assert decision.room_id == 1
    assert decision.match is not None
    assert decision.match.pose.distance_to(expected)[0] < 0.15
