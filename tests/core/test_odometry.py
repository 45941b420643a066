"""The odometry check: a recognition in the robot's room must agree with its own motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roomrec_core import Decision, Match, Pose2, RoomModel
from roomrec_core.odometry import OdometryPrior, OdometryTolerance, check_with_odometry


def _recognized(room_id: int, pose: Pose2) -> Decision:
    return Decision("recognized", room_id, Match(pose, 0.9, 50, 60, 0.01))


@pytest.fixture
def model() -> RoomModel:
    rng = np.random.default_rng(0)
    return RoomModel.from_points(rng.uniform(-5.0, 5.0, (60, 2)))


def test_the_prior_composes_the_motion_onto_the_last_pose() -> None:
    prior = OdometryPrior.after(3, Pose2(1.0, 2.0, math.pi / 2), 0.5, Pose2(2.0, 0.0, 0.1))
    assert prior.room_id == 3
    assert prior.pose.distance_to(Pose2(1.0, 4.0, math.pi / 2 + 0.1))[0] < 1e-12
    assert prior.travel_m == pytest.approx(2.5)


def test_tolerance_grows_with_the_distance_travelled() -> None:
    tol = OdometryTolerance(base_m=0.5, base_rad=0.2, drift_per_m=0.1, drift_rad_per_m=0.01)
    pose, predicted = Pose2(1.2, 0.0, 0.0), Pose2(0.0, 0.0, 0.0)
    assert not tol.allows(pose, predicted, travel_m=0.0)
    assert tol.allows(pose, predicted, travel_m=7.0)  # 0.5 + 0.7 >= 1.2
    assert not tol.allows(Pose2(0.0, 0.0, 0.3), predicted, travel_m=5.0)  # 0.2 + 0.05 < 0.3


def test_a_recognition_where_the_odometry_puts_the_robot_stands(model: RoomModel) -> None:
    d = _recognized(1, Pose2(2.1, 0.1, 0.02))
    prior = OdometryPrior(1, Pose2(2.0, 0.0, 0.0), travel_m=2.0)
    assert check_with_odometry(d, prior, model) is d


def test_the_look_alike_turned_round_is_refused_with_places_to_look(model: RoomModel) -> None:
    d = _recognized(1, Pose2(-2.0, 0.0, math.pi))  # the same corridor, the other way
    prior = OdometryPrior(1, Pose2(2.0, 0.0, 0.0), travel_m=2.0)
    out = check_with_odometry(d, prior, model)
    assert out.outcome == "ambiguous" and out.room_id == 1 and out.match == d.match
    assert len(out.discriminating) > 0
    assert np.all(np.isfinite(out.discriminating))


def test_other_rooms_and_other_outcomes_are_not_checked(model: RoomModel) -> None:
    prior = OdometryPrior(1, Pose2(2.0, 0.0, 0.0), travel_m=0.0)
    elsewhere = _recognized(2, Pose2(-9.0, 4.0, 1.0))
    assert check_with_odometry(elsewhere, prior, model) is elsewhere
    unsure = Decision("ambiguous", 1, elsewhere.match)
    assert check_with_odometry(unsure, prior, model) is unsure
