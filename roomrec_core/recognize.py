"""Recognition: ``match`` one model against data, ``decide`` among candidate rooms."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.model import RoomModel

Outcome = Literal["recognized", "ambiguous", "unrecognized"]


@dataclass(frozen=True)
class Match:
    """The best fit of one model to one data set.

    Attributes
    ----------
    pose : Pose2
        The data (scan) frame expressed in the model (room) frame:
        ``p_model = pose.apply(p_data)``.
    matched_fraction : float
        Share of data points (occupied cells) with a model point within the match radius.
    matched_points : int
        Number of model points matched by a data point.
    data_points : int
        Number of data points (occupied cells).
    variance : float
        Transform variance: sum of squared model-to-nearest-data distances over
        matched model points, divided by (matched_points - 1), in m^2.
    """

    pose: Pose2
    matched_fraction: float
    matched_points: int
    data_points: int
    variance: float


@dataclass(frozen=True)
class Candidate:
    room_id: int
    match: Match


@dataclass(frozen=True)
class Decision:
    """Outcome of recognition over a set of candidate rooms.

    Attributes
    ----------
    outcome : {"recognized", "ambiguous", "unrecognized"}
    room_id : int or None
        The recognized room (or, when ambiguous, the best-scoring one).
    match : Match or None
        The match for ``room_id``.
    candidates : tuple of Candidate
        Every candidate that produced a match, best first.
    discriminating : ndarray, shape (K, 2)
        When ambiguous: places in the data (scan) frame where the competing
        hypotheses disagree; empty otherwise.
    """

    outcome: Outcome
    room_id: int | None
    match: Match | None
    candidates: tuple[Candidate, ...] = ()
    discriminating: FloatArray = field(default_factory=lambda: np.empty((0, 2)))


def match(model: RoomModel, data_points_xy: ArrayLike) -> Match | None:
    """Fit ``model`` to the data; ``None`` when no alignment could be formed."""
    raise NotImplementedError


def decide(
    candidates: Mapping[int, RoomModel], data_points_xy: ArrayLike, threshold: float = 0.7
) -> Decision:
    """Recognize the data among ``candidates`` (room id -> model)."""
    raise NotImplementedError
