"""Correspondences, weighted least squares over (x, y, theta), and the memo's fit quality.

Poses are handled in batches as arrays of shape (H, 3) holding ``(x, y, theta)`` of the data
(scan) frame in the model (room) frame; the loops over every data point of every guess run
in the compiled kernels of :mod:`roomrec_core.kernels`.

Nearest-model-point queries during the iterations go through a :class:`ModelLookup`: a fine
grid over the model whose cells hold the index of the model point nearest to the cell centre
(one array lookup per data point). The final polish and quality use exact nearest points
(:func:`roomrec_core.kernels.nearest_within`). A lookup is built once per model content and
kept in a :class:`ContentCache` bounded in bytes (``DERIVED_CACHE_BYTES``), shared with equal
models built later (a daemon reads its rooms afresh for every scan); a model object keeps
only its content key.
"""

from __future__ import annotations

import hashlib
import math
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, fields, is_dataclass
from typing import Generic, TypeVar

import numpy as np

from roomrec_core import kernels
from roomrec_core.geometry import FloatArray, Pose2, wrap_angle
from roomrec_core.model import RoomModel

IntArray = np.ndarray
T = TypeVar("T")


@dataclass(frozen=True, eq=False)
class ModelLookup:
    """Nearest-neighbour structures of one model, in the model frame.

    Attributes
    ----------
    points_xy : ndarray, shape (M, 2)
        Model points, metres.
    weights : ndarray, shape (M,)
        Model point weights (the weighted least squares uses them).
    origin_xy : ndarray, shape (2,)
        Model-frame position of the lower-left corner of grid cell (0, 0).
    cell_m : float
        Grid spacing of the lookup, metres.
    nearest : ndarray of int32, shape (H, W)
        Index of the model point nearest to each cell centre, -1 when none is within
        ``reach_m``; indexed ``[row = y, col = x]``; the border cells are all -1.
    cell_dist_m : ndarray of float32, shape (H, W)
        Distance from each cell centre to its nearest model point (``inf`` for none).
    reach_m : float
        Largest correspondence distance the lookup answers.
    """

    points_xy: FloatArray
    weights: FloatArray
    origin_xy: FloatArray
    cell_m: float
    nearest: IntArray
    cell_dist_m: np.ndarray
    reach_m: float


LOOKUP_CELL_M = 0.1
LOOKUP_REACH_M = 1.0
DERIVED_CACHE_BYTES = 256 * 2**20
"""Bytes of derived structures a :class:`DerivedCache` holds at most. A full loop fits every
room of a building (the real logs' largest: 250 views, a lookup grid of about 0.3 MB each)
without building any twice; at campus scale (100,000 rooms) memory stays bounded."""
_ENTRY_OVERHEAD_BYTES = 256  # the key, the dictionary slot and the object headers


def derived_nbytes(value: object) -> int:
    """Bytes of a derived structure: its array fields' buffers plus a fixed overhead."""
    arrays = (getattr(value, f.name) for f in fields(value)) if is_dataclass(value) else ()
    return _ENTRY_OVERHEAD_BYTES + sum(a.nbytes for a in arrays if isinstance(a, np.ndarray))


class ContentCache(Generic[T]):
    """A least-recently-used cache keyed by a model's points and weights, bounded in bytes.

    A caller that rebuilds equal models for every call (a daemon reading its rooms from a
    database, a process pool unpickling them) still builds each one's derived structures
    once: an unchanged room maps to the same key, an updated one to a new key. Thread-safe;
    holds at most ``max_bytes`` (as :func:`derived_nbytes` counts them; the most recent entry
    is kept even when it alone is larger).
    """

    def __init__(self, max_bytes: int) -> None:
        self._max_bytes = max_bytes
        self._bytes = 0
        self._items: OrderedDict[bytes, tuple[T, int]] = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def key(model: RoomModel) -> bytes:
        h = hashlib.blake2b(digest_size=20)
        h.update(np.ascontiguousarray(model.points_xy, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(model.weights, dtype=np.float64).tobytes())
        return h.digest()

    @property
    def nbytes(self) -> int:
        return self._bytes

    def __len__(self) -> int:
        return len(self._items)

    def get(self, key: bytes) -> T | None:
        with self._lock:
            found = self._items.get(key)
            if found is None:
                return None
            self._items.move_to_end(key)
            return found[0]

    def put(self, key: bytes, value: T) -> None:
        size = derived_nbytes(value)
        with self._lock:
            old = self._items.pop(key, None)
            self._bytes += size - (old[1] if old is not None else 0)
            self._items[key] = (value, size)
            while self._bytes > self._max_bytes and len(self._items) > 1:
                _, (_, dropped) = self._items.popitem(last=False)
                self._bytes -= dropped


class DerivedCache(Generic[T]):
    """Structures derived from a model, built once and shared by equal models: each model
    object remembers its content key (a few bytes, dropped with the model) and the structures
    live in a :class:`ContentCache` bounded to ``max_bytes``, so the models a process holds
    (100,000 of them at campus scale) do not each keep theirs."""

    def __init__(self, max_bytes: int = DERIVED_CACHE_BYTES) -> None:
        self._key_of: weakref.WeakKeyDictionary[RoomModel, bytes] = weakref.WeakKeyDictionary()
        self._by_content: ContentCache[T] = ContentCache(max_bytes)

    @property
    def nbytes(self) -> int:
        """Bytes of the structures held (as :func:`derived_nbytes` counts them)."""
        return self._by_content.nbytes

    def get(self, model: RoomModel, build: Callable[[RoomModel], T]) -> T:
        key = self._key_of.get(model)
        if key is None:
            key = ContentCache.key(model)
            self._key_of[model] = key
        found = self._by_content.get(key)
        if found is None:
            found = build(model)
            self._by_content.put(key, found)
        return found


_LOOKUPS: DerivedCache[ModelLookup] = DerivedCache()


def model_lookup(model: RoomModel) -> ModelLookup:
    """The (cached) lookup of ``model``: built on first use, dropped with the model.

    An equal model (same points and weights) seen recently shares the lookup already built.
    """
    return _LOOKUPS.get(model, lambda m: build_lookup(m.points_xy, m.weights))


def build_lookup(
    points_xy: FloatArray,
    weights: FloatArray,
    *,
    cell_m: float = LOOKUP_CELL_M,
    reach_m: float = LOOKUP_REACH_M,
) -> ModelLookup:
    """Build the nearest-point grid of a point set (see :class:`ModelLookup`)."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("cannot build a lookup of an empty model; add points first")
    # one extra cell all around answers "none": clipped indices of far points land there
    lo = pts.min(axis=0) - reach_m - cell_m
    hi = pts.max(axis=0) + reach_m + cell_m
    width, height = (np.ceil((hi - lo) / cell_m).astype(int) + 1).tolist()
    nearest, cell_dist = kernels.nearest_grid(
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        float(lo[0]),
        float(lo[1]),
        float(cell_m),
        int(width),
        int(height),
        float(reach_m + cell_m),
    )
    nearest[0, :] = nearest[-1, :] = nearest[:, 0] = nearest[:, -1] = -1
    cell_dist[nearest < 0] = np.inf
    return ModelLookup(
        points_xy=pts,
        weights=np.ascontiguousarray(weights, dtype=np.float64).reshape(-1),
        origin_xy=lo,
        cell_m=cell_m,
        nearest=nearest,
        cell_dist_m=cell_dist,
        reach_m=reach_m,
    )


def transform_batch(poses: FloatArray, points_xy: FloatArray) -> FloatArray:
    """Apply poses (H, 3) to points (N, 2): returns (H, N, 2)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    x, y = points_xy[:, 0], points_xy[:, 1]
    out = np.empty((len(poses), len(points_xy), 2))
    out[..., 0] = c[:, None] * x - s[:, None] * y + poses[:, 0:1]
    out[..., 1] = s[:, None] * x + c[:, None] * y + poses[:, 1:2]
    return out


def grid_args(lookup: ModelLookup) -> tuple[float, float, float, int, int]:
    """The lookup grid's geometry as the kernels take it: origin, 1 / cell, width, height."""
    h, w = lookup.nearest.shape
    return (
        float(lookup.origin_xy[0]),
        float(lookup.origin_xy[1]),
        1.0 / lookup.cell_m,
        int(w),
        int(h),
    )


def _share_args(
    lookup: ModelLookup, data_xy: FloatArray
) -> tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    tuple[np.ndarray, np.ndarray, float, float, float, int, int],
]:
    """The data's and the model's coordinates and the lookup table as the share kernels
    (``kernels.share_search``, ``kernels.share_optimum``) take them."""
    return (
        np.ascontiguousarray(data_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 1], dtype=np.float64),
        np.ascontiguousarray(lookup.points_xy[:, 0]),
        np.ascontiguousarray(lookup.points_xy[:, 1]),
        (lookup.cell_dist_m.ravel(), lookup.nearest.ravel(), *grid_args(lookup)),
    )


def count_inliers(
    lookup: ModelLookup, data_xy: FloatArray, poses: FloatArray, *, radius_m: float
) -> IntArray:
    """Data points within about ``radius_m`` of a model point, per pose: shape (H,).

    Uses the grid's cell-centre distances (accurate to half a grid cell): a fast score for
    ranking guesses, not the final quality.
    """
    poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
    counts: IntArray = kernels.count_inliers(
        np.ascontiguousarray(data_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 1], dtype=np.float64),
        lookup.cell_dist_m.ravel(),
        *grid_args(lookup),
        poses,
        float(radius_m),
    )
    return counts


def refine_poses(
    lookup: ModelLookup,
    data_xy: FloatArray,
    poses: FloatArray,
    *,
    radii_m: tuple[float, ...] = (0.9, 0.6, 0.45),
    final_radius_m: float = 0.3,
    max_iterations: int = 8,
    tol_m: float = 1e-3,
) -> FloatArray:
    """Iterate correspondences + weighted least squares from each initial pose, batched.

    Each iteration first finds every data point's nearest model point within the current
    radius (the memo: all matches first, then the least squares), then solves the weighted
    rigid fit with the matched model points' weights. The radius shrinks through ``radii_m``
    and then stays at ``final_radius_m`` until the poses move less than ``tol_m``.

    Returns
    -------
    ndarray, shape (H, 3)
        Refined poses of the data frame in the model frame.
    """
    schedule = list(radii_m) + [final_radius_m] * max(max_iterations - len(radii_m), 1)
    refined: FloatArray = kernels.refine_poses(
        np.ascontiguousarray(data_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 1], dtype=np.float64),
        np.ascontiguousarray(lookup.points_xy[:, 0]),
        np.ascontiguousarray(lookup.points_xy[:, 1]),
        lookup.weights,
        lookup.nearest.ravel(),
        *grid_args(lookup),
        np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3),
        np.asarray(schedule, dtype=np.float64),
        len(radii_m),
        float(tol_m),
    )
    return refined


def polish_pose(
    lookup: ModelLookup,
    data_xy: FloatArray,
    pose: Pose2,
    *,
    radius_m: float = 0.3,
    iterations: int = 5,
) -> Pose2:
    """A few exact correspondence + weighted least-squares iterations."""
    p = kernels.polish_pose(
        np.ascontiguousarray(data_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 1], dtype=np.float64),
        np.ascontiguousarray(lookup.points_xy[:, 0]),
        np.ascontiguousarray(lookup.points_xy[:, 1]),
        lookup.weights,
        np.array([pose.x, pose.y, pose.theta]),
        float(radius_m),
        int(iterations),
    )
    return Pose2(float(p[0]), float(p[1]), wrap_angle(float(p[2])))


SHARE_SEARCH_HALF_STEPS = 2
SHARE_SEARCH_LEVELS = 5
SHARE_SEARCH_MAX_MOVES = 6
# the first step of each search, in match radii: one cell, to reach a neighbouring optimum;
# a third of it, to climb the optimum the polish is in
SHARE_SEARCH_FIRST_STEPS = (1.0, 1.0 / 3.0)
SHARE_SEARCH_CONFIDENCE_Z = 3.0


def maximize_share(
    lookup: ModelLookup,
    data_xy: FloatArray,
    pose: Pose2,
    *,
    radius_m: float = 0.3,
    reach_m: float = 6.0,
    levels: int = SHARE_SEARCH_LEVELS,
    half_steps: int = SHARE_SEARCH_HALF_STEPS,
    max_moves: int = SHARE_SEARCH_MAX_MOVES,
    confidence_z: float = SHARE_SEARCH_CONFIDENCE_Z,
) -> Pose2:
    """The pose near ``pose`` that matches the most data points: the memo's quantity.

    Least squares minimizes the distances of the matched pairs, not the number of data
    points matched, which is what the threshold is applied to; on sparse, noisy data the two
    optima differ. This is a pattern search (:func:`roomrec_core.kernels.share_search`) over
    ``(x, y, theta)`` lattices of ``(2 half_steps + 1)^3`` poses around the pose, coarsest
    first, then halved ``levels - 1`` times: twice from the polished pose, first with steps
    of one match radius (a neighbouring optimum), then of a third of it (the optimum the
    polish is in), each rotation step moving a point at ``reach_m`` as far as the
    translation step; the better end wins. Counts are exact (:func:`fit_quality`'s
    ``matched_data_points``), ties go to the least sum of squared distances, and the pose
    only moves to a strictly better one, so the share at the returned pose is never below
    the share at ``pose``.
    """
    args = _share_args(lookup, data_xy)
    start = np.array([pose.x, pose.y, pose.theta])
    bound_m, bound_rad = pose_confidence(lookup, data_xy, pose, radius_m=radius_m)
    best, best_n = start, -1
    for first in SHARE_SEARCH_FIRST_STEPS:
        scales = first * radius_m * 0.5 ** np.arange(levels)
        p, n = kernels.share_search(
            *args,
            start,
            float(radius_m),
            scales,
            scales / reach_m,
            int(half_steps),
            int(max_moves),
            confidence_z * bound_m,
            confidence_z * bound_rad,
        )
        if n > best_n:
            best, best_n = p, n
    p = best
    return Pose2(float(p[0]), float(p[1]), wrap_angle(float(p[2])))


def pose_confidence(
    lookup: ModelLookup, data_xy: FloatArray, pose: Pose2, *, radius_m: float
) -> tuple[float, float]:
    """Standard errors of a least-squares pose, translation (m, per axis) and rotation (rad).

    The residual spread ``sigma`` of the matched pairs over the square root of their number
    ``n`` for the translation, and over ``sqrt(n)`` times the data's spread about its centroid
    for the rotation (the textbook errors of a rigid fit with isotropic noise).
    """
    q = fit_quality(lookup, data_xy, pose, radius_m=radius_m)
    if q.matched_model_points < 3 or not math.isfinite(q.variance_m2):
        return radius_m, radius_m / max(float(np.max(np.hypot(data_xy[:, 0], data_xy[:, 1]))), 1.0)
    sigma = math.sqrt(q.variance_m2)
    n = q.matched_model_points
    spread = float(np.sqrt(np.mean(np.sum((data_xy - data_xy.mean(axis=0)) ** 2, axis=1))))
    return sigma / math.sqrt(n), sigma / (math.sqrt(n) * max(spread, 1e-3))


# the neighbourhood of the share optimum about a pose: three match radii of translation either
# way (the brute-force reference of tests/core/test_share_search.py spans two about the true
# pose, and least-squares fits of sparse stereo views land up to one more away) and the rotation
# that moves a point at 6 m as far; boxes moving no point more than a thirtieth of a radius
# are not halved; at most 1000 boxes halved (about 8 ms on a 110-cell view)
SHARE_OPTIMUM_RADII = 3.0
SHARE_OPTIMUM_RESOLUTION_RADII = 1.0 / 30.0
SHARE_OPTIMUM_MAX_BOXES = 1000


def share_optimum(
    lookup: ModelLookup,
    data_xy: FloatArray,
    pose: Pose2,
    *,
    radius_m: float = 0.3,
    reach_m: float = 6.0,
    half_radii: float = SHARE_OPTIMUM_RADII,
    resolution_radii: float = SHARE_OPTIMUM_RESOLUTION_RADII,
    max_boxes: int = SHARE_OPTIMUM_MAX_BOXES,
) -> tuple[Pose2, int]:
    """The pose of the neighbourhood of ``pose`` matching the most data points, and that count.

    The neighbourhood is ``half_radii`` match radii of translation of the data's centroid
    either way and as much rotation about it as moves a point at ``reach_m`` that far. A
    branch and bound (:func:`roomrec_core.kernels.share_optimum`): boxes of poses are
    bounded by the data points their poses could bring within the radius, best first, and
    halved until none can beat the best count found, or down to boxes that move no point
    more than ``resolution_radii`` radii; at most ``max_boxes`` are split (the count is then
    the best found). The count is exact (:func:`fit_quality`'s ``matched_data_points`` at
    the returned pose) and never below the count at ``pose``.

    The neighbourhood reaches beyond :func:`maximize_share`'s confidence box: on sparse,
    noisy views the pose matching the most data often lies 0.1-0.4 m from the least-squares
    one. That pose is a worse estimate of the pose (the count is flat and noisy; on the
    intel pairs of ``bench.core_match``: median error 0.12 m, against 0.037 m for
    :func:`maximize_share`'s pose): ``match`` reports this count as the share, at its own
    pose, and keeps the bounded pose.
    """
    half_m = half_radii * radius_m
    p, n = kernels.share_optimum(
        *_share_args(lookup, data_xy),
        np.array([pose.x, pose.y, pose.theta]),
        float(radius_m),
        float(lookup.reach_m),
        float(half_m),
        float(half_m / reach_m),
        float(resolution_radii * radius_m),
        int(max_boxes),
    )
    return Pose2(float(p[0]), float(p[1]), wrap_angle(float(p[2]))), int(n)


@dataclass(frozen=True)
class FitQuality:
    """The memo's quality of one fit.

    Attributes
    ----------
    matched_model_points : int
        Model points whose nearest (transformed) data point is within the radius.
    variance_m2 : float
        Sum of squared model-to-nearest-data distances over the matched model points,
        divided by ``matched_model_points - 1``.
    matched_data_points : int
        Data points with a model point within the radius.
    data_points : int
        Number of data points.
    """

    matched_model_points: int
    variance_m2: float
    matched_data_points: int
    data_points: int

    @property
    def matched_fraction(self) -> float:
        return self.matched_data_points / self.data_points if self.data_points else 0.0


def fit_quality(
    lookup: ModelLookup, data_xy: FloatArray, pose: Pose2, *, radius_m: float = 0.3
) -> FitQuality:
    """Exact quality of ``pose`` (data frame in model frame)."""
    matched_data, n, sq = kernels.fit_quality(
        np.ascontiguousarray(data_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 1], dtype=np.float64),
        np.ascontiguousarray(lookup.points_xy[:, 0]),
        np.ascontiguousarray(lookup.points_xy[:, 1]),
        pose.x,
        pose.y,
        pose.theta,
        float(radius_m),
    )
    return FitQuality(
        matched_model_points=int(n),
        variance_m2=float(sq / (n - 1)) if n > 1 else math.inf,
        matched_data_points=int(matched_data),
        data_points=len(data_xy),
    )
