"""Same place or only alike: two room models under one transform.

The duplicate finder's test, taken at a transform someone already has (the duplicate finder's
own two fits, or the transform two fits of one scan imply): models ``a`` and ``b`` are the
same place under ``a_from_b`` when, after a least-squares refinement over mutual nearest
neighbours,

1. they overlap: at least ``threshold`` of the smaller model's points have a partner in the
   other (see :func:`overlap_at`), and
2. what each should have seen of the other is there: of the points of one model that the
   other's scan had an open line of sight to (:func:`view_agreement`), at least
   ``min_view_agreement`` have a partner.

Models that overlap but are not the same place are *look-alikes* (:class:`LookAlike`): a
corridor arm that looks like the opposite arm turned round, a room that fits itself turned
180 degrees. :mod:`roomrec_core.look_alikes` finds them in advance; ``decide`` then asks a lost
query to tell a room from its look-alikes.

Where a robot's map relates two rooms (:class:`RoomMap`: the rooms of one connected map in one
frame) it settles the question without a test: two fits are the same place when they put the
data at the same place of the map.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.model import RoomModel

REFINE_RADII_M = (0.3, 0.2, 0.15, 0.15)


@dataclass(frozen=True)
class LookAlike:
    """Another place that room models alike, known before a robot is lost in it.

    Attributes
    ----------
    room_id : int
        The other room (the room itself when it looks like itself moved or turned).
    room_from_other : Pose2
        Maps the other room's frame into this room's frame where the two look alike.
    overlap : float
        Share of the smaller model's points with a partner in the other under that
        transform, in [0, 1].
    """

    room_id: int
    room_from_other: Pose2
    overlap: float


def refine_transform(
    a_xy: FloatArray,
    b_xy: FloatArray,
    a_from_b: Pose2,
    radii_m: tuple[float, ...] = REFINE_RADII_M,
) -> Pose2:
    """Least-squares ``a_from_b`` over mutual nearest neighbours, for shrinking radii.

    Mutual pairs only: a cell whose mean moved because the two views saw different
    features in it has no mutual partner and drops out.
    """
    tree_a = cKDTree(a_xy)
    pose = a_from_b
    for radius in radii_m:
        moved = pose.apply(b_xy)
        d_ba, ia = tree_a.query(moved, distance_upper_bound=radius)
        d_ab, ib = cKDTree(moved).query(a_xy, distance_upper_bound=radius)
        nb = np.nonzero(np.isfinite(d_ba))[0]
        nb = nb[ib[ia[nb]] == nb]  # mutual: b's nearest in a has b as its nearest
        if len(nb) < 3:
            break
        src, dst = b_xy[nb], a_xy[ia[nb]]
        mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
        h = (src - mu_s).T @ (dst - mu_d)
        theta = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
        c, s = math.cos(theta), math.sin(theta)
        t = mu_d - np.array([[c, -s], [s, c]]) @ mu_s
        pose = Pose2(float(t[0]), float(t[1]), theta)
    return pose


def overlap_at(a: RoomModel, b: RoomModel, a_from_b: Pose2, radius_m: float) -> float:
    """Points of ``b`` with a point of ``a`` within ``radius_m`` under ``a_from_b``, over the
    size of the smaller model (capped at 1): the duplicate finder's overlap at a transform."""
    if len(a) == 0 or len(b) == 0:
        return 0.0
    d, _ = cKDTree(a.points_xy).query(a_from_b.apply(b.points_xy), distance_upper_bound=radius_m)
    return min(1.0, float(np.count_nonzero(np.isfinite(d))) / min(len(a), len(b)))


def view_agreement(a: RoomModel, b: RoomModel, a_from_b: Pose2, radius_m: float) -> float:
    """Share of the points of ``a`` that ``b`` should have seen which ``b`` has too.

    ``b`` should have seen a point of ``a`` when it is :func:`in_view` of ``b``.
    """
    a_in_b = a_from_b.inverse().apply(a.points_xy)
    expected = in_view(b, a_in_b, radius_m)
    if not np.any(expected):
        return 0.0
    dist, _ = cKDTree(b.points_xy).query(a_in_b[expected], distance_upper_bound=radius_m)
    return float(np.mean(np.isfinite(dist)))


def in_view(model: RoomModel, points_xy: FloatArray, radius_m: float) -> np.ndarray:
    """Which ``points_xy`` (in ``model``'s frame) the scan that made ``model`` should have seen.

    A point is in view when, seen from the model's origin, the model has points in about that
    direction (within one 10-degree sector) at least as far away: the line of sight was open
    that far. Points behind what the model saw (hidden by a corner or furniture), or in
    directions where it saw nothing (a blind spot), are not in view.
    """
    n_sectors = 36
    r = np.hypot(points_xy[:, 0], points_xy[:, 1])
    reach = np.zeros(n_sectors)
    if len(model):
        r_m = np.hypot(model.points_xy[:, 0], model.points_xy[:, 1])
        np.maximum.at(reach, _sector(model.points_xy, n_sectors), r_m)
    reach = np.maximum(reach, np.maximum(np.roll(reach, 1), np.roll(reach, -1)))
    return np.asarray(r <= reach[_sector(points_xy, n_sectors)] + radius_m)


def _sector(points_xy: FloatArray, n_sectors: int) -> np.ndarray:
    bearing = np.arctan2(points_xy[:, 1], points_xy[:, 0]) % (2.0 * math.pi)
    return np.minimum((bearing / (2.0 * math.pi) * n_sectors).astype(np.int64), n_sectors - 1)


def same_place_at(
    a: RoomModel,
    b: RoomModel,
    a_from_b: Pose2,
    *,
    threshold: float = 0.7,
    min_view_agreement: float = 0.8,
    radius_m: float = 0.3,
) -> Pose2 | None:
    """The refined ``a_from_b`` when ``a`` and ``b`` are the same place under it (the
    module's two criteria), else ``None``."""
    if len(a) < 3 or len(b) < 3:
        return None
    refined = refine_transform(a.points_xy, b.points_xy, a_from_b)
    if overlap_at(a, b, refined, radius_m) < threshold:
        return None
    view = min(
        view_agreement(a, b, refined, radius_m),
        view_agreement(b, a, refined.inverse(), radius_m),
    )
    return refined if view >= min_view_agreement else None


@dataclass(frozen=True)
class SamePlace:
    """Two rooms found to be one place: ``room_from_other`` maps ``other_id``'s frame into
    ``room_id``'s (for the merge job, which checks and merges them)."""

    room_id: int
    other_id: int
    room_from_other: Pose2


@dataclass(frozen=True)
class RoomMap:
    """What a robot's map says about its rooms.

    Attributes
    ----------
    building_from_room : mapping of int to Pose2
        The rooms the map relates, each in the frame of its connected map
        (:func:`roomrec_core.look_alikes.map_frames`).
    map_of : mapping of int to int or None
        Which connected map each room is in; ``None``: all in one.
    """

    building_from_room: Mapping[int, Pose2]
    map_of: Mapping[int, int] | None = None

    def related(self, a: int, b: int) -> bool:
        """Whether the map relates rooms ``a`` and ``b`` (both in it, in one connected map)."""
        known = self.building_from_room
        if a not in known or b not in known:
            return False
        return self.map_of is None or self.map_of.get(a) == self.map_of.get(b)

    def one_place(
        self, a: int, a_from_data: Pose2, b: int, b_from_data: Pose2, max_m: float, max_rad: float
    ) -> bool:
        """Whether fits of one data set to rooms ``a`` and ``b`` (which the map must relate)
        put the data at one place of the map: within ``max_m`` / ``max_rad``."""
        frames = self.building_from_room
        return (frames[a] @ a_from_data).within(frames[b] @ b_from_data, max_m, max_rad)
