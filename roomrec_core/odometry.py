"""Odometry as a check on recognition: the memo's "confirm that the robot follows the map".

A robot that reports its own motion between scans (wheel odometry, dead reckoning) predicts
where it stands in its room: its last pose there composed with the motion since. A building
can hold places that one view cannot tell apart (a corridor cross that looks the same turned
180 degrees); recognition then picks the look-alike with full confidence. The prediction
can: a recognition in the robot's room that lands far from it is not accepted.

Odometry drifts with the distance travelled, so the accepted disagreement grows with it
(:class:`OdometryTolerance`); after a recognition the drift starts again from zero.
A recognition in another room is not checked: the map does not hold the relation between
two rooms' frames (an edge only says that a robot crossed it).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from roomrec_core.geometry import Pose2
from roomrec_core.model import RoomModel
from roomrec_core.recognize import Decision, differences


@dataclass(frozen=True)
class OdometryTolerance:
    """How far a recognition may lie from the odometry's prediction.

    Attributes
    ----------
    base_m, base_rad : float
        Accepted disagreement right after a recognition (the fit's own error and the
        odometry's over one step).
    drift_per_m : float
        Translation drift of the odometry, metres per metre travelled.
    drift_rad_per_m : float
        Heading drift of the odometry, radians per metre travelled.
    """

    base_m: float = 0.5
    base_rad: float = 0.1745  # 10 degrees
    drift_per_m: float = 0.1
    drift_rad_per_m: float = 0.0349  # 2 degrees a metre

    def allows(self, pose: Pose2, predicted: Pose2, travel_m: float) -> bool:
        """Whether ``pose`` agrees with ``predicted`` after ``travel_m`` of odometry."""
        err_m, err_rad = pose.distance_to(predicted)
        return (
            err_m <= self.base_m + self.drift_per_m * travel_m
            and err_rad <= self.base_rad + self.drift_rad_per_m * travel_m
        )


@dataclass(frozen=True)
class OdometryPrior:
    """Where the robot's odometry puts it.

    Attributes
    ----------
    room_id : int
        The robot's room.
    pose : Pose2
        The predicted pose of the scan frame in that room's frame.
    travel_m : float
        Distance travelled by odometry since the pose was last fixed by a recognition.
    """

    room_id: int
    pose: Pose2
    travel_m: float

    @staticmethod
    def after(room_id: int, last_pose: Pose2, travel_m: float, motion: Pose2) -> OdometryPrior:
        """The prior after moving by ``motion`` (this scan's frame in the previous one's)
        from ``last_pose`` (the previous scan's pose in the room)."""
        return OdometryPrior(room_id, last_pose @ motion, travel_m + math.hypot(motion.x, motion.y))


def check_with_odometry(
    decision: Decision,
    prior: OdometryPrior,
    model: RoomModel,
    *,
    tolerance: OdometryTolerance = OdometryTolerance(),
    radius_m: float = 0.3,
) -> Decision:
    """Refuse a recognition in the prior's room that disagrees with the odometry.

    Parameters
    ----------
    decision : Decision
        From :func:`~roomrec_core.recognize.decide`.
    prior : OdometryPrior
        The robot's predicted pose.
    model : RoomModel
        The prior's room model.

    Returns
    -------
    Decision
        Unchanged, unless it recognized the prior's room at a pose ``tolerance`` does not
        allow: then ``ambiguous``, with ``discriminating`` the places (data frame) where the
        model seen from the fit and from the prediction differ.
    """
    if (
        decision.outcome != "recognized"
        or decision.room_id != prior.room_id
        or decision.match is None
        or tolerance.allows(decision.match.pose, prior.pose, prior.travel_m)
    ):
        return decision
    from_fit = decision.match.pose.inverse().apply(model.points_xy)
    from_prior = prior.pose.inverse().apply(model.points_xy)
    places = differences(from_fit, from_prior, radius_m)
    return dataclasses.replace(decision, outcome="ambiguous", discriminating=places)
