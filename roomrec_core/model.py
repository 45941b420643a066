"""Weighted room models: the memo's grid abstraction, built up and maintained over time."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from roomrec_core.geometry import FloatArray, Pose2, as_points
from roomrec_core.grid import CELL_SIZE_M, occupied_cells

NO_VIEWPOINTS: FloatArray = np.empty((0, 2))
NO_VIEWPOINTS.setflags(write=False)


@dataclass(frozen=True, eq=False)
class RoomModel:
    """A room model in its own (room) frame.

    Attributes
    ----------
    points_xy : ndarray, shape (N, 2)
        Feature locations in the room frame, metres (refined weighted means).
    weights : ndarray, shape (N,)
        Confidence of each point; 1 when first seen.
    last_seen_s : ndarray, shape (N,)
        Clock time (seconds since the epoch) each point was last seen.
    sightings : ndarray, shape (N,)
        How many data points have been merged into each point (for refinement).
    uses : int
        How many times the model has been used (recognized against) so far.
    cell_size_m : float
        Grid spacing of the representation.
    viewpoints_xy : ndarray, shape (K, 2)
        Where the scans the model was built from were taken, room frame, metres (one per
        spot, closer ones than a cell kept once). Empty for a model that does not know (one
        stored before viewpoints were kept): recognition then counts every data point
        against it; see :mod:`roomrec_core.viewpoints`.

    Notes
    -----
    The arrays are read-only. ``weights``, ``last_seen_s`` or ``sightings`` that hold one
    value for every point (as a new model's do) are kept as a broadcast of that value, so a
    campus of single-view rooms costs about the points alone (``np.ascontiguousarray`` makes
    a plain copy for code that needs one).
    """

    points_xy: FloatArray
    weights: FloatArray
    last_seen_s: FloatArray = field(default_factory=lambda: np.empty(0))
    sightings: FloatArray = field(default_factory=lambda: np.empty(0))
    uses: int = 0
    cell_size_m: float = CELL_SIZE_M
    viewpoints_xy: FloatArray = field(default_factory=lambda: NO_VIEWPOINTS)

    def __post_init__(self) -> None:
        n = len(self.points_xy)
        views = np.array(self.viewpoints_xy, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(views)):
            raise ValueError("viewpoints_xy holds NaN or infinite values; drop those rows")
        views.setflags(write=False)
        # no viewpoints: one shared empty array (a campus of such rooms pays nothing for it)
        object.__setattr__(self, "viewpoints_xy", views if len(views) else NO_VIEWPOINTS)
        pts = as_points(self.points_xy)
        w = np.asarray(self.weights, dtype=np.float64).reshape(-1)
        seen = np.asarray(self.last_seen_s, dtype=np.float64).reshape(-1)
        sight = np.asarray(self.sightings, dtype=np.float64).reshape(-1)
        if len(seen) == 0:
            seen = np.zeros(n)
        if len(sight) == 0:
            sight = np.ones(n)
        if not (len(w) == len(seen) == len(sight) == n):
            raise ValueError(
                "points_xy, weights, last_seen_s and sightings must have the same length, got "
                f"{n}, {len(w)}, {len(seen)}, {len(sight)}"
            )
        for name, arr in (
            ("points_xy", pts),
            ("weights", _compact(w)),
            ("last_seen_s", _compact(seen)),
            ("sightings", _compact(sight)),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @staticmethod
    def from_points(
        points_xy: ArrayLike,
        *,
        seen_at_s: float = 0.0,
        cell_size_m: float = CELL_SIZE_M,
        viewpoint_xy: tuple[float, float] | None = None,
    ) -> RoomModel:
        """A new model from one scan's groundplane points: one point per occupied cell, weight 1.

        ``viewpoint_xy`` is where the scan was taken, in its own frame (the origin for a
        scan taken from one spot, as a stereo scan turning in place is): the model then
        knows what it could have seen (``viewpoints_xy``). ``None`` (the default) for data
        gathered along a path (a laser view pasted over metres of travel has no one spot).
        """
        cells = occupied_cells(points_xy, cell_size_m=cell_size_m)
        n = len(cells)
        return RoomModel(
            points_xy=cells,
            weights=np.ones(n),
            last_seen_s=np.full(n, float(seen_at_s)),
            sightings=np.ones(n),
            cell_size_m=cell_size_m,
            viewpoints_xy=NO_VIEWPOINTS if viewpoint_xy is None else np.array([viewpoint_xy]),
        )

    def __len__(self) -> int:
        return len(self.points_xy)


def _compact(values: FloatArray) -> FloatArray:
    """One value repeated (a new model's weights, sightings and time) as a read-only
    broadcast of that value: 8 bytes instead of 8 a point, the same array to every reader."""
    if len(values) > 1 and np.all(values == values[0]):
        return np.broadcast_to(values[:1].copy(), values.shape)
    return values


WEIGHT_SCHEMES: tuple[str, ...] = ("increment", "recency", "time_decay", "use_decay")


@dataclass(frozen=True)
class MaintenanceConfig:
    """How model-point weights evolve as data is merged (memo, Section 6).

    Attributes
    ----------
    scheme : {"increment", "recency", "time_decay", "use_decay"}
        ``increment``: the memo's scheme; a new point weighs 1 and gains 1 each time a
        data point overlaps it. Weights never fall, so nothing is ever pruned at the
        default threshold; a vanished point only fades *relative* to the others.
        ``recency``: the current data weighs more than memory; at each merge the
        existing weights are divided by ``recency_gain`` and overlapped points gain 1
        (an exponential memory: a point seen every time tends to
        ``recency_gain / (recency_gain - 1)``, a point no longer seen halves per use
        with the default gain).
        ``time_decay``: as ``increment``, but weights fade with the clock time since
        the point was last seen, halving every ``half_life_s``.
        ``use_decay``: as ``increment``, but the weight of every point not seen in a
        use of the model is multiplied by ``use_decay_factor``.
    half_life_s : float
        Half-life of a weight under ``time_decay``, seconds.
    use_decay_factor : float
        Weight multiplier, per use, for points not seen in that use (``use_decay``), in (0, 1].
    recency_gain : float
        How much more the current data counts than memory (``recency``), at least 1.
    prune_below : float
        Points whose (current) weight falls below this are dropped; non-negative.
    match_radius_m : float
        A model point is overlapped by a data point within this distance, metres.
    """

    scheme: str = "increment"
    half_life_s: float = 7 * 86400.0
    use_decay_factor: float = 0.9
    recency_gain: float = 2.0
    prune_below: float = 0.3
    match_radius_m: float = CELL_SIZE_M

    def __post_init__(self) -> None:
        if self.scheme not in WEIGHT_SCHEMES:
            raise ValueError(
                f"scheme must be one of {', '.join(WEIGHT_SCHEMES)}, got {self.scheme!r}"
            )
        if not (math.isfinite(self.half_life_s) and self.half_life_s > 0):
            raise ValueError(
                f"half_life_s must be a positive number of seconds, got {self.half_life_s}"
            )
        if not (0.0 < self.use_decay_factor <= 1.0):
            raise ValueError(
                "use_decay_factor must be in (0, 1] (1 disables the decay), "
                f"got {self.use_decay_factor}"
            )
        if not (math.isfinite(self.recency_gain) and self.recency_gain >= 1.0):
            raise ValueError(
                "recency_gain must be at least 1 (1 makes it the increment scheme), "
                f"got {self.recency_gain}"
            )
        if not (math.isfinite(self.prune_below) and self.prune_below >= 0.0):
            raise ValueError(
                "prune_below must be a non-negative weight (0 disables pruning), "
                f"got {self.prune_below}"
            )
        if not (math.isfinite(self.match_radius_m) and self.match_radius_m > 0):
            raise ValueError(
                f"match_radius_m must be a positive distance in metres, got {self.match_radius_m}"
            )


DEFAULT_CONFIG = MaintenanceConfig()


def _decayed(
    weights: FloatArray, last_seen_s: FloatArray, now_s: float, config: MaintenanceConfig
) -> FloatArray:
    """Weights as of ``now_s``: time decay for ``time_decay``, unchanged otherwise."""
    if config.scheme != "time_decay":
        return np.array(weights, dtype=np.float64)
    age_s = np.maximum(float(now_s) - last_seen_s, 0.0)
    out: FloatArray = weights * np.exp2(-age_s / config.half_life_s)
    return out


def current_weights(
    model: RoomModel, *, now_s: float, config: MaintenanceConfig = DEFAULT_CONFIG
) -> FloatArray:
    """The model's point weights at clock time ``now_s``, shape (N,).

    Under ``time_decay`` the stored weights are the weights as of each point's
    ``last_seen_s`` and fade from there, halving every ``half_life_s``; for the other
    schemes the stored weights are returned unchanged.
    """
    return _decayed(model.weights, model.last_seen_s, now_s, config)


def prune(model: RoomModel, *, min_weight: float) -> RoomModel:
    """Drop the points whose stored weight is below ``min_weight`` (and any non-positive)."""
    if not (math.isfinite(min_weight) and min_weight >= 0.0):
        raise ValueError(f"min_weight must be a non-negative weight, got {min_weight}")
    keep = (model.weights >= min_weight) & (model.weights > 0.0)
    return _subset(model, keep)


def apply_decay(
    model: RoomModel, *, now_s: float, config: MaintenanceConfig = DEFAULT_CONFIG
) -> RoomModel:
    """Apply the scheme's decay at ``now_s`` and prune the points that fell below threshold.

    Points whose current weight (see ``current_weights``) is below
    ``config.prune_below`` are removed. Under ``time_decay`` the weights of the kept
    points stay anchored at their ``last_seen_s`` (the decay is a function of the
    clock), so the decay job may run any number of times without decaying a point
    twice; read ``current_weights`` for the decayed values. ``uses`` is unchanged.
    """
    now = _decayed(model.weights, model.last_seen_s, now_s, config)
    keep = (now >= config.prune_below) & (now > 0.0)
    return _subset(model, keep)


def merge_scan(
    model: RoomModel,
    data_points_xy: ArrayLike,
    room_from_scan: Pose2,
    *,
    now_s: float,
    config: MaintenanceConfig = DEFAULT_CONFIG,
) -> RoomModel:
    """Merge one recognized scan into the model (memo, Sections 5 and 6).

    Parameters
    ----------
    model : RoomModel
        The model, in the room frame.
    data_points_xy : array_like, shape (N, 2)
        The scan's groundplane points in the scan frame, metres.
    room_from_scan : Pose2
        The scan frame in the room frame (``Match.pose``).
    now_s : float
        Clock time of the scan, seconds since the epoch.
    config : MaintenanceConfig
        Weighting scheme, pruning threshold and overlap radius.

    Returns
    -------
    RoomModel
        A new model: each model point overlapped by data gains weight per the scheme,
        moves to the running mean of its sightings and is marked seen at ``now_s``;
        data cells that overlap nothing enter with weight 1; ``uses`` grows by one;
        points below ``config.prune_below`` go; the scan's spot joins the viewpoints.
    """
    # 1. The data as the memo's grid cells (in the scan frame), then in the room frame.
    cells = occupied_cells(data_points_xy, cell_size_m=model.cell_size_m)
    data_room = room_from_scan.apply(cells)

    # 2. Which model point each data cell overlaps (its nearest within the radius).
    owner, hit_count, hit_sum = _overlap_sums(model, data_room, config.match_radius_m)
    hit = hit_count > 0

    # 3. Weights per scheme, as of now.
    w = _merged_weights(model, hit, now_s, config)

    # 4. Refine the overlapped points' locations: running mean over sightings, one
    #    sighting per scan at the mean of the cells that overlap the point.
    points, sightings, last_seen = _refined_points(model, hit, hit_count, hit_sum, now_s)

    # 5. New points for the cells that overlap nothing.
    fresh = data_room[owner < 0]
    ones = np.ones(len(fresh))
    merged = RoomModel(
        points_xy=np.vstack([points, fresh]),
        weights=np.concatenate([w, ones]),
        last_seen_s=np.concatenate([last_seen, ones * float(now_s)]),
        sightings=np.concatenate([sightings, ones]),
        uses=model.uses + 1,
        cell_size_m=model.cell_size_m,
        viewpoints_xy=_with_viewpoints(model, np.array([[room_from_scan.x, room_from_scan.y]])),
    )
    return apply_decay(merged, now_s=now_s, config=config)  # 6. Low-weight pruning.


def _overlap_sums(
    model: RoomModel, data_room: FloatArray, radius_m: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Which model point each data cell overlaps, and what each model point collects.

    Returns
    -------
    owner : ndarray of int, shape (M,)
        Each data cell's nearest model point within ``radius_m``, -1 for none.
    hit_count : ndarray, shape (N,)
        How many data cells each model point owns.
    hit_sum : ndarray, shape (N, 2)
        The sum of those cells' locations (room frame).
    """
    owner = _overlaps(model.points_xy, data_room, radius_m)
    n = len(model)
    hit_count = np.bincount(owner[owner >= 0], minlength=n).astype(np.float64)
    hit_sum = np.zeros((n, 2))
    np.add.at(hit_sum, owner[owner >= 0], data_room[owner >= 0])
    return owner, hit_count, hit_sum


def _merged_weights(
    model: RoomModel, hit: np.ndarray, now_s: float, config: MaintenanceConfig
) -> FloatArray:
    """The model points' weights after a scan overlapping the points ``hit``, per scheme."""
    w = _decayed(model.weights, model.last_seen_s, now_s, config)
    if config.scheme == "recency":
        w = w / config.recency_gain
    elif config.scheme == "use_decay":
        w = np.where(hit, w, w * config.use_decay_factor)
    w = w + hit.astype(np.float64)
    if config.scheme == "time_decay":
        # Points not seen keep their weight anchored at their own last sighting.
        w = np.where(hit, w, model.weights)
    return w


def _refined_points(
    model: RoomModel, hit: np.ndarray, hit_count: FloatArray, hit_sum: FloatArray, now_s: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Locations, sighting counts and last sightings after a sighting of the points ``hit``.

    A hit point moves to the running mean of its sightings, this scan's sighting being
    the mean ``hit_sum / hit_count`` of the data cells that overlap it, and is marked
    seen at ``now_s``.
    """
    sightings = model.sightings + hit
    seen_mean = hit_sum / np.maximum(hit_count, 1.0)[:, None]
    points = np.where(
        hit[:, None],
        (model.points_xy * model.sightings[:, None] + seen_mean) / sightings[:, None],
        model.points_xy,
    )
    last_seen = np.where(hit, float(now_s), model.last_seen_s)
    return points, sightings, last_seen


def merge_models(
    survivor: RoomModel,
    absorbed: RoomModel,
    survivor_from_absorbed: Pose2,
    *,
    config: MaintenanceConfig = DEFAULT_CONFIG,
) -> RoomModel:
    """Combine two models of the same place, the way model and data are combined.

    The absorbed model's points are brought into the survivor's frame. Where an
    absorbed point overlaps a survivor point (within ``config.match_radius_m``) the
    two become one point: weights add, the location is the mean weighted by
    sightings, sightings add and ``last_seen_s`` is the later one. Other absorbed
    points are kept as they are. ``uses`` add. Under ``time_decay`` weights are
    first brought to a common time (the later ``last_seen_s``) before adding. Points
    whose stored weight is below ``config.prune_below`` are dropped. The viewpoints join.

    Returns
    -------
    RoomModel
        The merged model, in the survivor's frame.
    """
    other = survivor_from_absorbed.apply(absorbed.points_xy)
    owner = _overlaps(survivor.points_xy, other, config.match_radius_m)
    into = owner >= 0

    # Latest sighting per survivor point, over itself and what folds into it.
    last_seen = np.array(survivor.last_seen_s, dtype=np.float64)
    np.maximum.at(last_seen, owner[into], absorbed.last_seen_s[into])

    # Weights (under time_decay carried to that common time), then summed.
    w = np.array(survivor.weights, dtype=np.float64)
    w_other = np.array(absorbed.weights, dtype=np.float64)
    if config.scheme == "time_decay":
        w = _age_to(survivor.weights, survivor.last_seen_s, last_seen, config)
        w_other[into] = _age_to(
            absorbed.weights[into], absorbed.last_seen_s[into], last_seen[owner[into]], config
        )
    np.add.at(w, owner[into], w_other[into])

    # Locations: mean weighted by sightings.
    s = np.array(survivor.sightings, dtype=np.float64)
    acc = survivor.points_xy * s[:, None]
    np.add.at(acc, owner[into], other[into] * absorbed.sightings[into, None])
    np.add.at(s, owner[into], absorbed.sightings[into])
    points = acc / s[:, None]

    merged = RoomModel(
        points_xy=np.vstack([points, other[~into]]),
        weights=np.concatenate([w, w_other[~into]]),
        last_seen_s=np.concatenate([last_seen, absorbed.last_seen_s[~into]]),
        sightings=np.concatenate([s, absorbed.sightings[~into]]),
        uses=survivor.uses + absorbed.uses,
        cell_size_m=survivor.cell_size_m,
        viewpoints_xy=_merged_viewpoints(survivor, absorbed, survivor_from_absorbed),
    )
    return prune(merged, min_weight=config.prune_below)


def _merged_viewpoints(
    survivor: RoomModel, absorbed: RoomModel, survivor_from_absorbed: Pose2
) -> FloatArray:
    """Both models' viewpoints in the survivor's frame; none when either has none (the
    merged model would not know all the spots it was seen from)."""
    if len(absorbed.viewpoints_xy) == 0:
        return NO_VIEWPOINTS
    return _with_viewpoints(survivor, survivor_from_absorbed.apply(absorbed.viewpoints_xy))


def _age_to(
    weights: FloatArray, last_seen_s: FloatArray, to_s: FloatArray, config: MaintenanceConfig
) -> FloatArray:
    """Time-decayed weights carried from ``last_seen_s`` to ``to_s`` (element-wise)."""
    age_s = np.maximum(to_s - last_seen_s, 0.0)
    out: FloatArray = weights * np.exp2(-age_s / config.half_life_s)
    return out


def _overlaps(model_xy: FloatArray, data_xy: FloatArray, radius_m: float) -> np.ndarray:
    """For each data point, the index of its nearest model point within ``radius_m``, else -1."""
    if len(model_xy) == 0 or len(data_xy) == 0:
        return np.full(len(data_xy), -1, dtype=np.int64)
    dist, idx = cKDTree(model_xy).query(data_xy, distance_upper_bound=radius_m)
    return np.where(np.isfinite(dist), idx, -1).astype(np.int64)


def _subset(model: RoomModel, keep: np.ndarray) -> RoomModel:
    return RoomModel(
        points_xy=model.points_xy[keep],
        weights=model.weights[keep],
        last_seen_s=model.last_seen_s[keep],
        sightings=model.sightings[keep],
        uses=model.uses,
        cell_size_m=model.cell_size_m,
        viewpoints_xy=model.viewpoints_xy,
    )


def _with_viewpoints(model: RoomModel, new_xy: FloatArray) -> FloatArray:
    """The model's viewpoints and the new ones (room frame), a new one closer than a cell
    to one already kept left out; none when the model has none (it does not know where it
    was built from, and one spot alone would understate what it saw)."""
    views = model.viewpoints_xy
    if len(views) == 0:
        return views
    for v in np.asarray(new_xy, dtype=np.float64).reshape(-1, 2):
        if np.min(np.hypot(*(views - v).T)) >= model.cell_size_m:
            views = np.vstack([views, v])
    return views
