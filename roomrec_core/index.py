"""Cheap pose-invariant pre-ranking of rooms for lost mode.

When the robot is lost, its data must be compared with every room model. The full
fit (:func:`roomrec_core.recognize.match`) costs milliseconds per room, so a loop over
thousands of rooms is too slow. This module ranks all rooms at once with a cheap
descriptor that does not depend on the pose of the data, and keeps the few rooms
worth the full fit.

Descriptor
----------
The *pair-vector histogram* of a point set: every pair of points ``(p_i, p_j)`` gives
the vector ``p_j - p_i``; its length ``r`` and its direction ``phi`` (modulo pi, as a
pair has no order) are accumulated, with bilinear soft binning, into an
``(r, phi)`` histogram. It is

* invariant to translation (differences of points),
* rotated by a cyclic shift along ``phi`` when the point set rotates,
* additive over pairs, so for a partial view (the data sees part of the room from
  another place) the data's histogram is, up to noise, a part of the model's.

Stages
------
1. Every room: the cosine similarity of the square-rooted histograms (square roots
   damp the strong peaks that every rectangular room has along its walls), maximised
   over the cyclic shift, i.e. over all rotations at once by FFT along ``phi``. One
   ``einsum`` over a (frequency, radial bin, room) array scores every room. The best
   shift is also a rotation estimate, modulo pi (refined to sub-bin by a parabola).
2. The best ``shortlist_fraction`` of the rooms (at least ``shortlist_min``): a
   translation vote under that rotation and under it plus pi (the best
   ``second_rotation_rooms`` also under their second correlation peak, since a
   corridor or a Manhattan room can correlate best at a wrong turn). Every model
   point minus every rotated data point votes on a coarse grid; the fullest cell
   gives a pose.
3. The best-voted poses (``verify`` of them, at least twice ``keep``): the share of
   the data with a model point within ``match_radius_m`` at that pose, after one
   translation-only refinement, which is what the full fit measures.

Rooms come back ordered by that share, then by votes, then by stage-one similarity.
The index has no notion of a threshold: it only orders rooms, so the full fit of the
kept rooms still decides.

Caching
-------
Descriptors are computed once per :class:`RoomModel` object (the models are frozen)
and kept in a weak-key cache, so they go away with the models. The stacked matrix of
all descriptors of one candidate set is cached for the last few sets seen, keyed by
the identity of the models, so repeated lost-mode calls with the same in-memory
models cost only the scoring. A caller may also keep a :class:`RoomIndex` itself.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from roomrec_core.geometry import FloatArray, as_points
from roomrec_core.model import RoomModel


@dataclass(frozen=True)
class IndexConfig:
    """Options of the pair-vector descriptor and of the three ranking stages.

    Attributes
    ----------
    min_pair_m, max_pair_m : float
        Pair lengths counted in the descriptor, metres. Very short pairs have a noisy
        direction; very long ones are rarely seen in both views.
    pair_bin_m : float
        Radial bin width of the histogram, metres.
    angle_bins : int
        Direction bins over [0, pi); the rotation resolution of stage one is
        ``pi / angle_bins``.
    shortlist_min, shortlist_fraction : int, float
        Stage one keeps ``max(keep, shortlist_min, shortlist_fraction * rooms)`` rooms
        for the translation vote of stage two.
    vote_points : int
        At most this many data points (evenly spread) vote in stage two.
    vote_cell_m : float
        Cell of the translation vote, metres.
    second_rotation_rooms : int
        The best this many rooms of stage one are also voted under their second-best
        rotation (a corridor or a Manhattan room can correlate best at a wrong turn).
    verify : int
        How many of the best-voted poses (at least ``2 * keep``) are checked against
        the model's points.
    verify_points : int
        At most this many data points (evenly spread) are checked per pose.
    min_share : float
        Rooms whose estimated matched share of the data is below this are not kept:
        they cannot reach the recognition threshold (0.7) nor rival a winner (0.9 of
        it). In one measurement (light generator of ``bench.core_lost``, 1,000 rooms)
        every kept room whose full fit reached 0.63 had an estimated share of at least
        0.49. Set it negative to keep ``keep`` rooms always.
    match_radius_m : float
        A data point agrees with the model at a voted pose when a model point lies
        within this distance (as in the full fit).
    """

    min_pair_m: float = 0.45
    max_pair_m: float = 9.0
    pair_bin_m: float = 0.2
    angle_bins: int = 72
    shortlist_min: int = 100
    shortlist_fraction: float = 0.05
    vote_points: int = 32
    vote_cell_m: float = 0.4
    match_radius_m: float = 0.3
    second_rotation_rooms: int = 50
    verify: int = 1000
    verify_points: int = 256
    min_share: float = 0.35

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_pair_m < self.max_pair_m:
            raise ValueError(
                f"need 0 <= min_pair_m < max_pair_m, got {self.min_pair_m}, {self.max_pair_m}"
            )
        if self.pair_bin_m <= 0.0 or self.vote_cell_m <= 0.0:
            raise ValueError("pair_bin_m and vote_cell_m must be positive metres")
        if self.angle_bins < 4 or self.angle_bins % 2:
            raise ValueError(f"angle_bins must be an even number >= 4, got {self.angle_bins}")
        if self.shortlist_min < 1 or not 0.0 <= self.shortlist_fraction <= 1.0:
            raise ValueError("need shortlist_min >= 1 and 0 <= shortlist_fraction <= 1")
        if self.second_rotation_rooms < 0:
            raise ValueError(f"second_rotation_rooms must be >= 0: {self.second_rotation_rooms}")
        if min(self.vote_points, self.verify, self.verify_points) < 1:
            raise ValueError("vote_points, verify and verify_points must be >= 1")
        if self.match_radius_m <= 0.0:
            raise ValueError(f"match_radius_m must be positive, got {self.match_radius_m}")

    @property
    def radial_bins(self) -> int:
        return int(math.ceil((self.max_pair_m - self.min_pair_m) / self.pair_bin_m))

    def shortlist_size(self, n_rooms: int, keep: int) -> int:
        """How many rooms of stage one go on to stage two."""
        frac = int(math.ceil(self.shortlist_fraction * n_rooms))
        return min(n_rooms, max(keep, self.shortlist_min, frac))


DEFAULT_CONFIG = IndexConfig()
_VOTE_SIDE = 64  # the toroidal translation grid has 64 x 64 cells (25.6 m at 0.4 m)
_VOTE_SHIFT = 4096.0  # cells added to model points so that translations are positive


def pair_histogram(points_xy: ArrayLike, *, config: IndexConfig = DEFAULT_CONFIG) -> FloatArray:
    """The pair-vector histogram of a point set.

    Parameters
    ----------
    points_xy : array_like, shape (N, 2)
        Points in any frame, metres.
    config : IndexConfig
        Bin layout.

    Returns
    -------
    ndarray, shape (R, A)
        Soft pair counts by length bin (``R = config.radial_bins``, from
        ``min_pair_m``) and direction bin (``A = config.angle_bins`` over [0, pi)).
    """
    pts = as_points(points_xy)
    n_r, n_a = config.radial_bins, config.angle_bins
    hist = np.zeros(n_r * n_a)
    if len(pts) < 2:
        return hist.reshape(n_r, n_a)
    i, j = np.triu_indices(len(pts), k=1)
    d = pts[j] - pts[i]
    r = np.hypot(d[:, 0], d[:, 1])
    inside = (r >= config.min_pair_m) & (r < config.max_pair_m)
    d, r = d[inside], r[inside]
    phi = np.arctan2(d[:, 1], d[:, 0]) % np.pi
    # Bilinear soft binning: radial bins clamp at the ends, direction bins wrap.
    fr = (r - config.min_pair_m) / config.pair_bin_m - 0.5
    fa = phi / (np.pi / n_a) - 0.5
    r0 = np.floor(fr)
    a0 = np.floor(fa)
    wr1, wa1 = fr - r0, fa - a0
    r0i = r0.astype(np.int64)
    a0i = a0.astype(np.int64)
    for dr, w_r in ((0, 1.0 - wr1), (1, wr1)):
        ri = np.clip(r0i + dr, 0, n_r - 1)
        for da, w_a in ((0, 1.0 - wa1), (1, wa1)):
            ai = (a0i + da) % n_a
            hist += np.bincount(ri * n_a + ai, weights=w_r * w_a, minlength=n_r * n_a)
    return hist.reshape(n_r, n_a)


def _spectrum(points_xy: FloatArray, config: IndexConfig) -> NDArray[np.float32]:
    """Unit-norm square-rooted histogram, Fourier transformed along direction.

    Returns shape (K, 2R): for each of the ``K = angle_bins // 2 + 1`` frequencies the
    real parts over the R radial bins, then the imaginary parts.
    """
    h = np.sqrt(pair_histogram(points_xy, config=config))
    norm = float(np.linalg.norm(h))
    if norm > 0.0:
        h /= norm
    f = np.fft.rfft(h, axis=1).T
    return np.concatenate([f.real, f.imag], axis=1).astype(np.float32)


@dataclass(frozen=True, eq=False)
class _ModelDescriptor:
    spectrum: NDArray[np.float32]  # (K, 2R)


class _Descriptors:
    """Per-model descriptors, computed once per (model object, config)."""

    def __init__(self) -> None:
        self._cache: weakref.WeakKeyDictionary[RoomModel, dict[IndexConfig, _ModelDescriptor]] = (
            weakref.WeakKeyDictionary()
        )
        self._lock = threading.Lock()

    def get(self, model: RoomModel, config: IndexConfig) -> _ModelDescriptor:
        with self._lock:
            per_model = self._cache.setdefault(model, {})
            found = per_model.get(config)
        if found is None:
            found = _ModelDescriptor(_spectrum(model.points_xy, config))
            per_model[config] = found
        return found


_DESCRIPTORS = _Descriptors()


class RoomIndex:
    """All rooms' descriptors stacked for one vectorized ranking.

    Build once for a set of models and call :meth:`rank` for every lost-mode query;
    :func:`prerank` keeps the last few of these itself.

    Parameters
    ----------
    models : mapping of int to RoomModel
        Room id -> model (room frame).
    config : IndexConfig
        Descriptor and ranking options.
    """

    def __init__(self, models: Mapping[int, RoomModel], *, config: IndexConfig = DEFAULT_CONFIG):
        self.config = config
        self.room_ids = np.fromiter(models.keys(), dtype=np.int64, count=len(models))
        models_list = list(models.values())
        # Weak references only: a cached index must not keep dropped models alive.
        self._refs = [weakref.ref(m) for m in models_list]
        n_k = config.angle_bins // 2 + 1
        # (K, 2R, M): frequency, real then imaginary radial bins, room (innermost, so
        # that scoring streams over rooms).
        self._spectra = np.empty((n_k, 2 * config.radial_bins, len(models_list)), np.float32)
        for n, model in enumerate(models_list):
            found = _DESCRIPTORS.get(model, config)
            self._spectra[:, :, n] = found.spectrum
        self._counts = np.array([len(m) for m in models_list], dtype=np.int64)
        self._starts = np.cumsum(self._counts) - self._counts
        self._points = (
            np.concatenate([m.points_xy for m in models_list]) if models_list else np.empty((0, 2))
        )
        # Every room's points in one tree, each room moved far from all the others, so
        # that one query checks poses in many rooms at once.
        extent = float(np.max(np.abs(self._points))) if len(self._points) else 0.0
        spacing = 2.0 * extent + 100.0
        n_side = max(1, int(math.ceil(math.sqrt(len(models_list)))))
        slot = np.arange(len(models_list))
        self._offsets = np.stack([slot % n_side, slot // n_side], axis=1) * spacing
        self._tree = (
            cKDTree(self._points + np.repeat(self._offsets, self._counts, axis=0))
            if len(self._points)
            else None
        )

    def __len__(self) -> int:
        return len(self._refs)

    def holds(self, models: Mapping[int, RoomModel]) -> bool:
        """Whether this index was built from exactly these model objects and ids."""
        if len(models) != len(self._refs):
            return False
        if not np.array_equal(np.fromiter(models.keys(), np.int64, len(models)), self.room_ids):
            return False
        return all(ref() is m for ref, m in zip(self._refs, models.values(), strict=True))

    def shape_scores(self, data_points_xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Stage one for every room: descriptor similarity and rotation estimate.

        Parameters
        ----------
        data_points_xy : array_like, shape (N, 2)
            The data (scan frame), metres.

        Returns
        -------
        score : ndarray, shape (M,)
            Cosine similarity in [0, 1] at the best rotation, per room (index order).
        theta_mod_pi : ndarray, shape (M,)
            The rotation (model from data) at which it is reached, radians in [0, pi);
            the true rotation is this or this plus pi.
        """
        n_a, n_r = self.config.angle_bins, self.config.radial_bins
        q = _spectrum(as_points(data_points_xy, name="data_points_xy"), self.config)
        # C[k, m] = sum_r M[k, r, m] * conj(Q[k, r]) gives corr[s, m] = sum q[phi] m[phi + s].
        # With M = a + ib and Q = c + id: Re C = a.c + b.d, Im C = b.c - a.d. einsum runs
        # without BLAS threads, which stall when the machine's cores are busy.
        c, d = q[:, :n_r], q[:, n_r:]
        vec = np.stack([np.concatenate([c, d], axis=1), np.concatenate([-d, c], axis=1)], axis=1)
        parts = np.einsum("krm,ksr->ksm", self._spectra, vec)
        corr = np.fft.irfft(parts[:, 0, :] + 1j * parts[:, 1, :], n=n_a, axis=0)
        score, theta = _peak(corr, np.argmax(corr, axis=0))
        return score.astype(np.float64), theta

    def _second_rotation(self, data: FloatArray, rooms: NDArray[np.intp]) -> FloatArray:
        """For the given rooms, the rotation (mod pi) of the best correlation peak at
        least 20 degrees away from the best one (Manhattan rooms have several)."""
        n_a, n_r = self.config.angle_bins, self.config.radial_bins
        q = _spectrum(data, self.config)
        c, d = q[:, :n_r], q[:, n_r:]
        vec = np.stack([np.concatenate([c, d], axis=1), np.concatenate([-d, c], axis=1)], axis=1)
        parts = np.einsum("krm,ksr->ksm", self._spectra[:, :, rooms], vec)
        corr = np.fft.irfft(parts[:, 0, :] + 1j * parts[:, 1, :], n=n_a, axis=0)
        first = np.argmax(corr, axis=0)
        gap = int(math.ceil(math.radians(20.0) / (math.pi / n_a)))
        away = np.abs((np.arange(n_a)[:, None] - first[None, :] + n_a // 2) % n_a - n_a // 2)
        masked = np.where(away >= gap, corr, -np.inf)
        return _peak(corr, np.argmax(masked, axis=0))[1]

    def rank(self, data_points_xy: ArrayLike, *, keep: int) -> list[int]:
        """Room ids most likely to match the data, best first (at most ``keep``).

        Parameters
        ----------
        data_points_xy : array_like, shape (N, 2)
            The data (scan frame), metres.
        keep : int
            How many room ids to return.

        Returns
        -------
        list of int
            Rooms whose estimated matched share is below ``config.min_share`` are left
            out, so fewer than ``keep`` may come back.
        """
        return [rid for rid, _ in self.rank_scored(data_points_xy, keep=keep)]

    def rank_scored(self, data_points_xy: ArrayLike, *, keep: int) -> list[tuple[int, float]]:
        """As :meth:`rank`, with each room's estimated matched share of the data.

        The share is -1 for a room whose pose was not checked (it had too few votes).
        """
        if keep < 0:
            raise ValueError(f"keep must be >= 0, got {keep}")
        data = as_points(data_points_xy, name="data_points_xy")
        n_rooms = len(self._refs)
        if keep == 0 or n_rooms == 0:
            return []
        if len(data) < 2:
            # Nothing to rank by: keep the mapping order.
            return [(int(i), -1.0) for i in self.room_ids[:keep]]
        # A fixed order of the points, so that the ranking does not depend on theirs.
        data = data[np.lexsort((data[:, 1], data[:, 0]))]
        # 1. descriptor similarity (and a rotation estimate) for every room
        score, theta = self.shape_scores(data)
        n_short = self.config.shortlist_size(n_rooms, keep)
        if n_short < n_rooms:
            short = np.argpartition(-score, n_short - 1)[:n_short]
        else:
            short = np.arange(n_rooms)
        # 2. translation vote under that rotation (theta and theta + pi), shortlist only;
        #    the best rooms also under their second-best rotation
        n_s = len(short)
        n_second = min(n_s, self.config.second_rotation_rooms)
        second = np.argpartition(-score[short], n_second - 1)[:n_second] if n_second else short[:0]
        owner = np.concatenate([np.arange(n_s), second])  # position in short
        slots = short[owner]
        extra = self._second_rotation(data, short[second]) if n_second else np.empty(0)
        thetas = np.concatenate([theta[short], extra])
        n_v = len(slots)
        rot, trans, peak = self._vote_poses(data, slots, thetas)
        # 3. matched share of the data at the best-voted poses, after refinement
        n_verify = min(2 * n_v, max(self.config.verify, 2 * keep))
        best = np.argpartition(-peak, n_verify - 1)[:n_verify]
        sample = data[:: max(1, int(math.ceil(len(data) / self.config.verify_points)))]
        shares = self._matched_shares(sample, slots[best % n_v], rot[best], trans[best])
        matched = np.full(n_s, -1.0)
        np.maximum.at(matched, owner[best % n_v], shares)
        room_peak = np.zeros(n_s)
        np.maximum.at(room_peak, np.concatenate([owner, owner]), peak)
        order = np.lexsort((-score[short], -room_peak, -matched))[:keep]
        order = order[matched[order] >= self.config.min_share]
        return [(int(self.room_ids[short[i]]), float(matched[i])) for i in order]

    def _vote_poses(
        self, data: FloatArray, rooms: NDArray[np.intp], theta_mod_pi: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The best-voted pose (model from data) of each room under its rotation estimate.

        Every model point minus every rotated data point votes for a translation (for
        both ``theta`` and ``theta + pi``) on a toroidal grid of ``vote_cell_m`` cells
        (64 x 64, so translations 64 cells apart share a cell; a second grid, offset by
        half a cell each way, catches the clusters the first one splits). The fullest
        cell of each rotation wins; its translation is the mean of the votes that fell in it.

        Returns
        -------
        theta : ndarray, shape (2S,)
            Rotation, radians: ``theta_mod_pi`` then ``theta_mod_pi + pi``.
        translation : ndarray, shape (2S, 2)
            The voted translation of each, metres.
        votes : ndarray, shape (2S,)
            The votes in the winning cell over the number of voting data points.
        """
        cfg = self.config
        hyp, rot_x, rot_y, n_a = _rotated_anchors(data, theta_mod_pi, cfg)
        label, model = self._vote_model(rooms)
        n_s = len(rooms)
        lin = _vote_cells(model, rot_x, rot_y, label, n_s)
        win_grid, win_bin = _winning_cells(lin, n_s)
        trans, n_in = _cell_means(lin, win_grid, win_bin, model, rot_x, rot_y, label, n_s)
        return hyp, trans * cfg.vote_cell_m, n_in / max(n_a, 1)

    def _vote_model(self, rooms: NDArray[np.intp]) -> tuple[NDArray[np.intp], NDArray[np.float32]]:
        """The rooms' points in vote cells, with the room (position in ``rooms``) of each.

        The points are shifted by ``_VOTE_SHIFT`` cells so that every translation is
        positive (then truncation is floor).

        Returns
        -------
        label : ndarray of int, shape (P,)
        model : ndarray of float32, shape (P, 2)
        """
        counts = self._counts[rooms]
        label = np.repeat(np.arange(len(rooms)), counts)
        gather = np.repeat(self._starts[rooms] - np.cumsum(counts) + counts, counts)
        picked = gather + np.arange(len(label))
        model = (self._points[picked] / self.config.vote_cell_m + _VOTE_SHIFT).astype(np.float32)
        return label, model

    def _matched_shares(
        self, data: FloatArray, rooms: NDArray[np.intp], theta: FloatArray, trans: FloatArray
    ) -> FloatArray:
        """Share of the data within ``match_radius_m`` of each room's points at each pose.

        Parameters
        ----------
        data : ndarray, shape (N, 2)
            The data, scan frame.
        rooms : ndarray, shape (H,)
            Room (index position) of each pose.
        theta, trans : ndarray, shapes (H,) and (H, 2)
            The poses (model from data); each is first refined twice by rigid least
            squares over the pairs within twice and once the match radius.

        Returns
        -------
        ndarray, shape (H,)
        """
        n_h, n = len(rooms), len(data)
        if self._tree is None or n_h == 0:
            return np.zeros(n_h)
        radius = self.config.match_radius_m
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        moved = (
            np.stack([c * data[:, 0] - s * data[:, 1], s * data[:, 0] + c * data[:, 1]], axis=-1)
            + trans[:, None, :]
        )  # (H, N, 2), model frame
        offset = self._offsets[rooms][:, None, :]
        hyp = np.repeat(np.arange(n_h), n)
        for bound in (2.0 * radius, radius):
            flat = (moved + offset).reshape(-1, 2)
            dist, idx = self._tree.query(flat, distance_upper_bound=bound)
            near = np.isfinite(dist)
            h = hyp[near]
            src = moved.reshape(-1, 2)[near]
            dst = self._tree.data[idx[near]] - offset[h, 0]
            moved = _rigid_fits(src, dst, h, moved)
        flat = (moved + offset).reshape(-1, 2)
        dist, _ = self._tree.query(flat, distance_upper_bound=radius)
        return np.isfinite(dist).reshape(n_h, n).mean(axis=1)


def _rotated_anchors(
    data: FloatArray, theta_mod_pi: FloatArray, config: IndexConfig
) -> tuple[FloatArray, NDArray[np.float32], NDArray[np.float32], int]:
    """The voting data points, in vote cells, rotated by each rotation hypothesis.

    A deterministic, evenly spread subset of the data (at most about
    ``config.vote_points``) keeps the vote cheap.

    Returns
    -------
    hyp : ndarray, shape (2S,)
        The rotations: ``theta_mod_pi`` then ``theta_mod_pi + pi``.
    rot_x, rot_y : ndarray of float32, shape (2S, A)
        The rotated anchors' coordinates.
    n_a : int
        The number of anchors ``A``.
    """
    stride = max(1, int(math.ceil(len(data) / config.vote_points)))
    anchors = data[::stride] / config.vote_cell_m  # in vote cells
    hyp = np.concatenate([theta_mod_pi, theta_mod_pi + np.pi])  # (2S,)
    c, s = np.cos(hyp)[:, None], np.sin(hyp)[:, None]
    # The data rotated into each room's frame: (2S, A) per coordinate.
    rot_x = (c * anchors[:, 0] - s * anchors[:, 1]).astype(np.float32)
    rot_y = (s * anchors[:, 0] + c * anchors[:, 1]).astype(np.float32)
    return hyp, rot_x, rot_y, len(anchors)


_VOTE_OFFSETS = (0.0, 0.5)  # the two vote grids, the second offset by half a cell each way


def _vote_cells(
    model: NDArray[np.float32],
    rot_x: NDArray[np.float32],
    rot_y: NDArray[np.float32],
    label: NDArray[np.intp],
    n_s: int,
) -> NDArray[np.int32]:
    """The vote cell of every (model point, anchor) pair, on each grid, for each half-turn.

    Returns
    -------
    ndarray of int32, shape (2, 2, P, A)
        Grid, half (``theta`` or ``theta + pi``), model point, anchor: the linear index
        ``(h * side + kx) * side + ky`` of hypothesis ``h``'s cell.
    """
    side = _VOTE_SIDE
    n_cells = side * side
    lin = np.empty((len(_VOTE_OFFSETS), 2, len(label), rot_x.shape[1]), dtype=np.int32)
    mask = np.int32(side - 1)
    for half in (0, 1):
        h = label + half * n_s
        base = (h * n_cells).astype(np.int32)[:, None]
        ux = model[:, 0:1] - rot_x[h]  # (P, A), positive
        uy = model[:, 1:2] - rot_y[h]
        for k, offset in enumerate(_VOTE_OFFSETS):
            kx = (ux + np.float32(offset)).astype(np.int32) & mask
            ky = (uy + np.float32(offset)).astype(np.int32) & mask
            np.add(base, (kx << 6) | ky, out=lin[k, half])
    return lin


def _winning_cells(lin: NDArray[np.int32], n_s: int) -> tuple[NDArray[np.intp], NDArray[np.int64]]:
    """The fullest cell of each hypothesis, on the better of the two grids.

    Returns
    -------
    win_grid : ndarray of int, shape (2S,)
        The grid whose fullest cell holds more votes.
    win_bin : ndarray of int, shape (2S,)
        That cell's linear index (as in :func:`_vote_cells`).
    """
    n_cells = _VOTE_SIDE * _VOTE_SIDE
    peak = np.empty((len(_VOTE_OFFSETS), 2 * n_s))
    cell = np.empty((len(_VOTE_OFFSETS), 2 * n_s), dtype=np.int64)
    for k in range(len(_VOTE_OFFSETS)):
        votes = np.bincount(lin[k].ravel(), minlength=2 * n_s * n_cells)
        votes = votes.reshape(2 * n_s, n_cells)
        cell[k] = np.argmax(votes, axis=1)
        peak[k] = votes[np.arange(2 * n_s), cell[k]]
    hr = np.arange(2 * n_s)
    win_grid = np.argmax(peak, axis=0)  # (2S,)
    win_bin = hr * n_cells + cell[win_grid, hr]
    return win_grid, win_bin


def _cell_means(
    lin: NDArray[np.int32],
    win_grid: NDArray[np.intp],
    win_bin: NDArray[np.int64],
    model: NDArray[np.float32],
    rot_x: NDArray[np.float32],
    rot_y: NDArray[np.float32],
    label: NDArray[np.intp],
    n_s: int,
) -> tuple[FloatArray, NDArray[np.intp]]:
    """The mean translation (vote cells) of the votes in each winning cell, and their number.

    Returns
    -------
    trans : ndarray, shape (2S, 2)
    n_in : ndarray of int, shape (2S,)
    """
    found = []
    for half in (0, 1):
        h = label + half * n_s
        hit = lin[win_grid[h], half, np.arange(len(label)), :] == win_bin[h][:, None]
        p_hit, a_hit = np.nonzero(hit)
        found.append((p_hit, a_hit, label[p_hit] + half * n_s))
    p_idx, a_idx, h_idx = (np.concatenate(parts) for parts in zip(*found, strict=True))
    tx = model[p_idx, 0] - rot_x[h_idx, a_idx] - _VOTE_SHIFT
    ty = model[p_idx, 1] - rot_y[h_idx, a_idx] - _VOTE_SHIFT
    n_in = np.bincount(h_idx, minlength=2 * n_s)
    trans = (
        np.stack([np.bincount(h_idx, tx, 2 * n_s), np.bincount(h_idx, ty, 2 * n_s)], axis=1)
        / np.maximum(n_in, 1)[:, None]
    )
    return trans, n_in


def _peak(corr: FloatArray, shift: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
    """Value and sub-bin rotation (mod pi) of each column's correlation at ``shift``:
    the vertex of the parabola through that bin and its neighbours."""
    n_a = corr.shape[0]
    cols = np.arange(corr.shape[1])
    value = corr[shift, cols]
    before, after = corr[(shift - 1) % n_a, cols], corr[(shift + 1) % n_a, cols]
    curvature = before - 2.0 * value + after
    safe = np.where(curvature < 0.0, curvature, -1.0)
    delta = np.where(curvature < 0.0, 0.5 * (before - after) / safe, 0.0)
    return value, ((shift + np.clip(delta, -0.5, 0.5)) * (np.pi / n_a)) % np.pi


def _rigid_fits(
    src: FloatArray, dst: FloatArray, group: NDArray[np.intp], points: FloatArray
) -> FloatArray:
    """Each group's ``points`` (G, N, 2) moved by the rigid transform that best maps its
    pairs ``src`` -> ``dst`` (K, 2) (``group`` (K,) says whose); groups with fewer than
    three pairs stay put."""
    n_g = len(points)
    cnt = np.bincount(group, minlength=n_g).astype(np.float64)
    ok = cnt >= 3
    safe = np.maximum(cnt, 1.0)[:, None]
    mu_s = np.stack([np.bincount(group, src[:, k], n_g) for k in (0, 1)], axis=1) / safe
    mu_d = np.stack([np.bincount(group, dst[:, k], n_g) for k in (0, 1)], axis=1) / safe
    sc, dc = src - mu_s[group], dst - mu_d[group]
    sxx = np.bincount(group, sc[:, 0] * dc[:, 0], n_g)
    syy = np.bincount(group, sc[:, 1] * dc[:, 1], n_g)
    sxy = np.bincount(group, sc[:, 0] * dc[:, 1], n_g)
    syx = np.bincount(group, sc[:, 1] * dc[:, 0], n_g)
    theta = np.where(ok, np.arctan2(sxy - syx, sxx + syy), 0.0)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    rel = points - mu_s[:, None, :]
    out = (
        np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], axis=-1)
        + mu_d[:, None, :]
    )
    return np.where(ok[:, None, None], out, points)


class _IndexCache:
    """The stacked indexes of the last few candidate sets, keyed by model identity."""

    def __init__(self, size: int = 2) -> None:
        self._size = size
        self._entries: list[RoomIndex] = []
        self._lock = threading.Lock()

    def get(self, models: Mapping[int, RoomModel], config: IndexConfig) -> RoomIndex:
        with self._lock:  # the daemon recognizes in worker threads
            for n, index in enumerate(self._entries):
                if index.config == config and index.holds(models):
                    self._entries.insert(0, self._entries.pop(n))
                    return index
            index = RoomIndex(models, config=config)
            self._entries = [index, *self._entries[: self._size - 1]]
            return index


_INDEXES = _IndexCache()


def prerank(
    models: Mapping[int, RoomModel],
    data_points_xy: ArrayLike,
    *,
    keep: int,
    config: IndexConfig = DEFAULT_CONFIG,
) -> list[int]:
    """Room ids worth the full fit, most promising first (at most ``keep`` of them).

    Parameters
    ----------
    models : mapping of int to RoomModel
        Room id -> model, each in its own room frame.
    data_points_xy : array_like, shape (N, 2)
        The data (scan frame), metres; any pose relative to the rooms.
    keep : int
        How many room ids to return.
    config : IndexConfig
        Descriptor and ranking options.

    Returns
    -------
    list of int
        At most ``keep`` room ids, best first. With fewer than two data points there
        is nothing to rank by and the first ``keep`` ids in mapping order come back.

    Notes
    -----
    Descriptors are cached per model object and the stacked index per set of model
    objects, so repeated calls with the same in-memory models only pay for scoring.
    """
    if keep < 0:
        raise ValueError(f"keep must be >= 0, got {keep}")
    if not models or keep == 0:
        return []
    return _INDEXES.get(models, config).rank(data_points_xy, keep=keep)
