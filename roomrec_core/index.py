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
0. Above ``descriptor_shortlist`` rooms (2,000), only that many (or ``descriptor_fraction``
   of the rooms, 10 %, when more: 10,000 of 100,000) go on to stage one: the rooms nearest
   to the data by a rotation-invariant descriptor (the magnitudes of the histogram's
   Fourier coefficients along ``phi``, whose inner product bounds stage one's correlation
   from above), found by an HNSW graph without looking at the others
   (:mod:`roomrec_core.shortlist`). Up to that many rooms, every room goes on.
1. Every room of stage zero's choice: the cosine similarity of the square-rooted
   histograms (square roots damp the strong peaks that every rectangular room has along
   its walls), maximised over the cyclic shift, i.e. over all rotations at once by FFT
   along ``phi``. One ``einsum`` over a (room, frequency, radial bin) array scores the
   rooms. The best shift is also a rotation estimate, modulo pi (refined to sub-bin by a
   parabola).
2. The best ``shortlist_fraction`` (30 %) of the rooms of stage one (at least ``shortlist_min``): a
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
A :class:`RoomIndex` holds, per room, the stage-one spectrum (float32), the descriptor and a
reference to the model's points; it is updated in place when models change (only new or
changed model objects, by identity, are computed again). :func:`prerank` keeps a few indexes
and serves each candidate set with the one that needs the fewest changes, so the daemon,
whose models change with every merged scan, pays for the changed rooms only. Stages two
and three run in compiled loops (:mod:`roomrec_core.index_kernels`): a 64 x 64 vote grid per
hypothesis, and the verified rooms' points bucketed per query.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roomrec_core import index_kernels, kernels
from roomrec_core.geometry import FloatArray, as_points
from roomrec_core.model import RoomModel
from roomrec_core.shortlist import DescriptorSearch, invariant_descriptor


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
        for the translation vote of stage two. The correlation ranks a partial view's
        room low while the vote, which counts the data points that agree at one pose,
        ranks it first: on ``bench.campus`` at 10,000 rooms (a pool of 2,000) the right room
        of 3 of 35 queries that fitting every model recognizes stood at 164-583 of the
        2,000 by correlation; handing on 5 % recognized 26 of 35, 25 % 28, 30 % 29 (40 %
        and every room also 29), for 28 ms more CPU a query (41 -> 69 ms). Up to 333 rooms
        the 100 of ``shortlist_min`` are more, so a building's own rooms rank as before.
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
    descriptor_shortlist : int
        Above this many rooms, stage one correlates only the rooms this many nearest by
        descriptor (stage zero).
    descriptor_fraction : float
        Stage zero keeps at least this share of the rooms: with many rooms a partial view's
        own room is ranked far down by the global descriptor (on ``bench.campus`` at
        100,000 rooms, by an exact search, the own room was among the 2,000 nearest for 17
        of 35 queries, the 5,000 for 25, the 10,000 for 29). With stage one handing on
        25 % or 40 %, 10 % (10,000 of 100,000) recognized 28 of 35 where 5 % recognized 25
        (8 %: 25), at 2.8 times the CPU of a query (83 -> 231 ms at 25 %, at a load average
        of 12 on 2 cores; stage zero's search took 81 ms of it before it examined ``k``
        candidates instead of ``2 k``).
    descriptor_frequencies : int
        The lowest frequencies along direction that the descriptor keeps (the rest carry
        little of a room's shape, and fewer dimensions search faster).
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
    shortlist_fraction: float = 0.3
    vote_points: int = 32
    vote_cell_m: float = 0.4
    match_radius_m: float = 0.3
    second_rotation_rooms: int = 50
    verify: int = 1000
    verify_points: int = 256
    min_share: float = 0.35
    descriptor_shortlist: int = 2000
    descriptor_fraction: float = 0.1
    descriptor_frequencies: int = 12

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
        if not 0.0 <= self.descriptor_fraction <= 1.0:
            raise ValueError(
                f"descriptor_fraction must be in [0, 1], got {self.descriptor_fraction}"
            )
        if self.descriptor_shortlist < 1:
            raise ValueError(f"descriptor_shortlist must be >= 1, got {self.descriptor_shortlist}")
        if not 1 <= self.descriptor_frequencies <= self.angle_bins // 2 + 1:
            raise ValueError(
                "descriptor_frequencies must be in [1, angle_bins // 2 + 1], "
                f"got {self.descriptor_frequencies}"
            )

    @property
    def radial_bins(self) -> int:
        return int(math.ceil((self.max_pair_m - self.min_pair_m) / self.pair_bin_m))

    def shortlist_size(self, n_rooms: int, keep: int) -> int:
        """How many rooms of stage one go on to stage two."""
        frac = int(math.ceil(self.shortlist_fraction * n_rooms))
        return min(n_rooms, max(keep, self.shortlist_min, frac))


DEFAULT_CONFIG = IndexConfig()
_NO_POINTS = np.empty((0, 2))
_VOTE_SIDE = index_kernels.VOTE_SIDE  # a toroidal grid of 64 x 64 cells (25.6 m at 0.4 m)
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
    hist = kernels.pair_counts(
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        float(config.min_pair_m),
        float(config.max_pair_m),
        float(config.pair_bin_m),
        int(n_r),
        int(n_a),
    )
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


_BLOCK = 4096  # spectra are stored in blocks of this many slots (the last one grows by doubling)


class RoomIndex:
    """Every room's descriptors, for one ranking of all rooms per query; updated in place.

    Build it for a set of models (or empty), call :meth:`rank` for every lost-mode query and
    :meth:`update` (or :meth:`add` / :meth:`remove`) when models change: only the changed
    rooms' descriptors are computed again. :func:`prerank` keeps a few of these itself.

    Parameters
    ----------
    models : mapping of int to RoomModel, optional
        Room id -> model (room frame).
    config : IndexConfig
        Descriptor and ranking options.

    Notes
    -----
    Per room it holds the stage-one spectrum (float32, ``(angle_bins // 2 + 1) * 2 *
    radial_bins`` values), the stage-zero descriptor and a reference to the model's points
    (shared with the model, not copied). Thread-safe.
    """

    def __init__(
        self,
        models: Mapping[int, RoomModel] | None = None,
        *,
        config: IndexConfig = DEFAULT_CONFIG,
    ) -> None:
        self.config = config
        self._lock = threading.RLock()
        self._shape = (config.angle_bins // 2 + 1, 2 * config.radial_bins)
        self._blocks: list[NDArray[np.float32]] = []  # spectra (_BLOCK, K, 2R) by slot
        self._points: list[FloatArray] = []  # by slot
        self._refs: list[weakref.ref[RoomModel] | None] = []  # by slot; None: free
        self._room = np.empty(0, np.int64)  # by slot; -1: free
        self._slot_of: dict[int, int] = {}
        self._free: list[int] = []
        dim = config.descriptor_frequencies * ((config.radial_bins + 1) // 2)
        self._search = DescriptorSearch(dim)
        # the mapping last updated to: its ids and its model objects, in its order
        self._last: tuple[list[int], list[RoomModel]] | None = None
        if models:
            self.update(models)

    def __len__(self) -> int:
        return len(self._slot_of)

    @property
    def room_ids(self) -> NDArray[np.int64]:
        """The rooms held, in index order (the order of :meth:`shape_scores`)."""
        return self._room[self._live_slots()]

    @property
    def nbytes(self) -> int:
        """Bytes the index holds beyond the models' own points (spectra, descriptors, graph)."""
        spectra = sum(b.nbytes for b in self._blocks)
        return spectra + self._search.nbytes + self._room.nbytes + 120 * len(self._slot_of)

    @property
    def graph_nbytes(self) -> int:
        """Bytes of the descriptor search (allocated by faiss, outside Python's tracing)."""
        return self._search.nbytes

    def _live_slots(self) -> NDArray[np.intp]:
        return np.flatnonzero(self._room >= 0)

    def _model_at(self, room_id: int) -> RoomModel | None:
        slot = self._slot_of.get(room_id)
        ref = None if slot is None else self._refs[slot]
        return None if ref is None else ref()

    def holds(self, models: Mapping[int, RoomModel]) -> bool:
        """Whether the index holds exactly these model objects under these ids."""
        with self._lock:
            if len(models) != len(self._slot_of):
                return False
            return all(self._model_at(rid) is m for rid, m in models.items())

    def changes(self, models: Mapping[int, RoomModel]) -> int:
        """How many rooms :meth:`update` would add, replace or remove to hold ``models``."""
        with self._lock:
            stale = sum(self._model_at(rid) is not m for rid, m in models.items())
            gone = sum(rid not in models for rid in self._slot_of)
            return stale + gone

    def update(self, models: Mapping[int, RoomModel]) -> int:
        """Hold exactly ``models``: rooms not among them are removed, new or changed ones
        (another model object with other points) are (re)computed. Returns the number of
        rooms removed or computed."""
        with self._lock:
            gone = [rid for rid in self._slot_of if rid not in models]
            for rid in gone:
                self.remove(rid)
            stale = {rid: m for rid, m in models.items() if self._model_at(rid) is not m}
            # an equal model read again (a daemon decoding its rooms anew) keeps its entry
            same = [rid for rid, m in stale.items() if self._same_points(rid, m)]
            for rid in same:
                slot, model = self._slot_of[rid], stale.pop(rid)
                self._refs[slot], self._points[slot] = weakref.ref(model), model.points_xy
            self._store(stale)
            self._last = (list(models), list(models.values()))
            return len(gone) + len(stale)

    def is_last(self, models: Mapping[int, RoomModel]) -> bool:
        """Whether ``models`` holds the very model objects under the same ids, in the same
        order, as the mapping of the last :meth:`update` (two list comparisons: no Python
        loop over the rooms, which costs a second at 100,000 rooms)."""
        with self._lock:
            if self._last is None or len(self._last[1]) != len(models):
                return False
            # list equality compares identical items as equal without calling __eq__, and
            # models compare by identity (eq=False): C-speed identity checks
            return list(models) == self._last[0] and list(models.values()) == self._last[1]

    def _same_points(self, room_id: int, model: RoomModel) -> bool:
        slot = self._slot_of.get(room_id)
        if slot is None:
            return False
        held = self._points[slot]
        return held is model.points_xy or np.array_equal(held, model.points_xy)

    def add(self, room_id: int, model: RoomModel) -> None:
        """Add a room, or replace the model of one held."""
        with self._lock:
            self._last = None
            self._store({room_id: model})

    def remove(self, room_id: int) -> None:
        """Forget a room (nothing happens for a room not held)."""
        with self._lock:
            self._last = None
            slot = self._slot_of.pop(int(room_id), None)
            if slot is None:
                return
            self._search.drop(np.array([slot]))
            self._refs[slot] = None
            self._points[slot] = _NO_POINTS
            self._room[slot] = -1
            self._free.append(slot)

    def _store(self, models: Mapping[int, RoomModel]) -> None:
        """Compute and place the descriptors of these rooms (new or replacing)."""
        if not models:
            return
        slots = np.array([self._slot_for(int(rid)) for rid in models], dtype=np.int64)
        vectors = np.empty((len(slots), self._search.dim), np.float32)
        for n, (slot, (rid, model)) in enumerate(zip(slots.tolist(), models.items(), strict=True)):
            spectrum = _spectrum(model.points_xy, self.config)
            self._blocks[slot // _BLOCK][slot % _BLOCK] = spectrum
            vectors[n] = invariant_descriptor(
                spectrum,
                frequencies=self.config.descriptor_frequencies,
                angle_bins=self.config.angle_bins,
            )
            self._points[slot] = model.points_xy
            self._refs[slot] = weakref.ref(model)
            self._room[slot] = int(rid)
        self._search.put(slots, vectors)

    def _slot_for(self, room_id: int) -> int:
        slot = self._slot_of.get(room_id)
        if slot is not None:
            return slot
        if self._free:
            slot = self._free.pop()
        else:
            slot = len(self._refs)
            block, row = divmod(slot, _BLOCK)
            if block >= len(self._blocks):
                self._blocks.append(np.zeros((min(_BLOCK, 64), *self._shape), np.float32))
            elif row >= len(self._blocks[block]):  # the last block doubles up to _BLOCK
                grown = np.zeros((min(_BLOCK, 2 * row), *self._shape), np.float32)
                grown[:row] = self._blocks[block]
                self._blocks[block] = grown
            self._refs.append(None)
            self._points.append(_NO_POINTS)
            self._room = np.concatenate([self._room, [-1]])
        self._slot_of[room_id] = slot
        return slot

    def _correlations(self, data: FloatArray, slots: NDArray[np.intp]) -> FloatArray:
        """The cyclic correlation of the data's histogram with each slot's, shape
        (angle_bins, S): entry ``[s, m]`` is ``sum_phi q[phi] m[phi + s]``."""
        n_a, n_r = self.config.angle_bins, self.config.radial_bins
        q = _spectrum(data, self.config)
        # C[m, k] = sum_r M[m, k, r] * conj(Q[k, r]) gives corr[s, m]. With M = a + ib and
        # Q = c + id: Re C = a.c + b.d, Im C = b.c - a.d: a compiled loop reading each
        # block in place (no BLAS threads, which stall when the machine's cores are busy).
        c, d = q[:, :n_r], q[:, n_r:]
        vec = np.stack([np.concatenate([c, d], axis=1), np.concatenate([-d, c], axis=1)], axis=1)
        vec = np.ascontiguousarray(vec, dtype=np.float32)
        parts = np.empty((len(slots), self._shape[0], 2), np.float32)
        block_of, row = np.divmod(np.asarray(slots, dtype=np.int64), _BLOCK)
        for b in np.unique(block_of).tolist():
            sel = np.flatnonzero(block_of == b)
            parts[sel] = index_kernels.spectrum_products(self._blocks[b], row[sel], vec)
        return np.fft.irfft(parts[..., 0] + 1j * parts[..., 1], n=n_a, axis=1).T

    def _stage_one(self, data: FloatArray) -> NDArray[np.intp]:
        """The slots worth the correlation: every room, or above ``descriptor_shortlist``
        rooms the most similar by the rotation-invariant descriptor (that many, or
        ``descriptor_fraction`` of the rooms when more)."""
        n_rooms = len(self._slot_of)
        frac = int(math.ceil(self.config.descriptor_fraction * n_rooms))
        n_short = max(self.config.descriptor_shortlist, frac)
        if n_rooms <= n_short:
            return self._live_slots()
        desc = invariant_descriptor(
            _spectrum(data, self.config),
            frequencies=self.config.descriptor_frequencies,
            angle_bins=self.config.angle_bins,
        )
        return np.sort(self._search.search(desc, n_short)).astype(np.intp)

    def descriptor_shortlist(self, data_points_xy: ArrayLike) -> NDArray[np.int64]:
        """The rooms stage one correlates for this data: every room held, or (above
        ``config.descriptor_shortlist`` rooms) the most similar by descriptor; index order."""
        data = as_points(data_points_xy, name="data_points_xy")
        with self._lock:
            return self._room[self._stage_one(data)]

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
        data = as_points(data_points_xy, name="data_points_xy")
        with self._lock:
            corr = self._correlations(data, self._live_slots())
        score, theta = _peak(corr, np.argmax(corr, axis=0))
        return score.astype(np.float64), theta

    def _second_rotation(self, data: FloatArray, slots: NDArray[np.intp]) -> FloatArray:
        """For the given slots, the rotation (mod pi) of the best correlation peak at
        least 20 degrees away from the best one (Manhattan rooms have several)."""
        n_a = self.config.angle_bins
        corr = self._correlations(data, slots)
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
        with self._lock:
            if keep == 0 or not self._slot_of:
                return []
            if len(data) < 2:
                # Nothing to rank by: keep the index order.
                return [(int(i), -1.0) for i in self.room_ids[:keep]]
        # A fixed order of the points, so that the ranking does not depend on theirs.
        data = data[np.lexsort((data[:, 1], data[:, 0]))]
        return self._ranked(data, keep)

    def _ranked(self, data: FloatArray, keep: int) -> list[tuple[int, float]]:
        """The three stages (after stage zero's choice of rooms); see the module docstring.

        Stages zero and one read the index under its lock; stages two and three work on the
        shortlisted rooms' points alone, so several threads vote and verify at once."""
        with self._lock:
            rooms, points, score, thetas, owner = self._shortlisted(data, keep)
        n_s, n_v = len(rooms), len(owner)
        if n_s == 0:  # the index was emptied since the caller looked
            return []
        rot, trans, peak = self._vote_poses(data, points, owner, thetas)
        # 3. matched share of the data at the best-voted poses, after refinement
        n_verify = min(2 * n_v, max(self.config.verify, 2 * keep))
        best = np.argpartition(-peak, n_verify - 1)[:n_verify]
        sample = data[:: max(1, int(math.ceil(len(data) / self.config.verify_points)))]
        shares = self._matched_shares(sample, points, owner[best % n_v], rot[best], trans[best])
        matched = np.full(n_s, -1.0)
        np.maximum.at(matched, owner[best % n_v], shares)
        room_peak = np.zeros(n_s)
        np.maximum.at(room_peak, np.concatenate([owner, owner]), peak)
        order = np.lexsort((-score, -room_peak, -matched))[:keep]
        order = order[matched[order] >= self.config.min_share]
        return [(int(rooms[i]), float(matched[i])) for i in order]

    def _shortlisted(
        self, data: FloatArray, keep: int
    ) -> tuple[NDArray[np.int64], list[FloatArray], FloatArray, FloatArray, NDArray[np.intp]]:
        """Stages zero and one: the rooms the vote looks at (caller holds the lock).

        Returns
        -------
        rooms : ndarray, shape (S,)
            The shortlisted room ids.
        points : list of ndarray
            Their points (room frames).
        score : ndarray, shape (S,)
            Their stage-one similarity.
        thetas : ndarray, shape (V,)
            The rotations (mod pi) to vote under: each room's best, then the best rooms'
            second-best.
        owner : ndarray of int, shape (V,)
            The room (position in ``rooms``) of each rotation.
        """
        # 0. above descriptor_shortlist rooms, only the most similar by descriptor
        pool = self._stage_one(data)
        # 1. correlation (and a rotation estimate) for every room of the pool
        corr = self._correlations(data, pool)
        score, theta = _peak(corr, np.argmax(corr, axis=0))
        n_short = self.config.shortlist_size(len(pool), keep)
        if n_short < len(pool):
            short = np.argpartition(-score, n_short - 1)[:n_short]
        else:
            short = np.arange(len(pool))
        # 2. translation vote under that rotation (theta and theta + pi), shortlist only;
        #    the best rooms also under their second-best rotation
        n_s = len(short)
        n_second = min(n_s, self.config.second_rotation_rooms)
        second = np.argpartition(-score[short], n_second - 1)[:n_second] if n_second else short[:0]
        owner = np.concatenate([np.arange(n_s), second])  # position in short
        extra = self._second_rotation(data, pool[short[second]]) if n_second else np.empty(0)
        thetas = np.concatenate([theta[short], extra])
        slots = pool[short]
        points = [self._points[slot] for slot in slots.tolist()]
        return self._room[slots], points, score[short], thetas, owner

    def _vote_poses(
        self,
        data: FloatArray,
        points: list[FloatArray],
        rooms: NDArray[np.intp],
        theta_mod_pi: FloatArray,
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
        pts = [points[r] for r in rooms.tolist()]
        ptr = np.concatenate([[0], np.cumsum([len(q) for q in pts])]).astype(np.int64)
        flat = np.concatenate(pts) if pts else np.empty((0, 2))
        model = (flat / cfg.vote_cell_m + _VOTE_SHIFT).astype(np.float32)
        trans, n_in = index_kernels.vote_poses(
            np.ascontiguousarray(model[:, 0]),
            np.ascontiguousarray(model[:, 1]),
            ptr,
            rot_x,
            rot_y,
            np.asarray(_VOTE_OFFSETS, dtype=np.float32),
            np.float32(_VOTE_SHIFT),
        )
        return hyp, trans * cfg.vote_cell_m, n_in / max(n_a, 1)

    def _matched_shares(
        self,
        data: FloatArray,
        points: list[FloatArray],
        rooms: NDArray[np.intp],
        theta: FloatArray,
        trans: FloatArray,
    ) -> FloatArray:
        """Share of the data within ``match_radius_m`` of each room's points at each pose.

        Parameters
        ----------
        data : ndarray, shape (N, 2)
            The data, scan frame.
        points : list of ndarray
            The rooms' points (room frames).
        rooms : ndarray, shape (H,)
            Room (position in ``points``) of each pose.
        theta, trans : ndarray, shapes (H,) and (H, 2)
            The poses (model from data); each is first refined twice by rigid least
            squares over the pairs within twice and once the match radius.

        Returns
        -------
        ndarray, shape (H,)
        """
        unique, position = np.unique(rooms, return_inverse=True)
        pts = [points[r] for r in unique.tolist()]
        ptr = np.concatenate([[0], np.cumsum([len(q) for q in pts])]).astype(np.int64)
        if len(rooms) == 0 or ptr[-1] == 0:
            return np.zeros(len(rooms))
        flat = np.concatenate(pts)
        return index_kernels.verify_shares(
            np.ascontiguousarray(data[:, 0], dtype=np.float64),
            np.ascontiguousarray(data[:, 1], dtype=np.float64),
            np.ascontiguousarray(flat[:, 0], dtype=np.float64),
            np.ascontiguousarray(flat[:, 1], dtype=np.float64),
            ptr,
            position.astype(np.int64),
            np.ascontiguousarray(theta, dtype=np.float64),
            np.ascontiguousarray(trans[:, 0], dtype=np.float64),
            np.ascontiguousarray(trans[:, 1], dtype=np.float64),
            float(self.config.match_radius_m),
        )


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


class _IndexCache:
    """A few indexes kept for the candidate sets seen: a set is served by the index that
    needs the fewest rooms changed to hold it (updated in place), or by a new one when
    every kept index would need more changes than building afresh."""

    def __init__(self, size: int = 2) -> None:
        self._size = size
        self._entries: list[RoomIndex] = []
        self._lock = threading.Lock()

    def get(self, models: Mapping[int, RoomModel], config: IndexConfig) -> RoomIndex:
        with self._lock:  # the daemon recognizes in worker threads
            for n, index in enumerate(self._entries):
                if index.config == config and index.is_last(models):
                    self._entries.insert(0, self._entries.pop(n))
                    return index
            costs = [
                (index.changes(models), n)
                for n, index in enumerate(self._entries)
                if index.config == config
            ]
            cost, n = min(costs, default=(len(models) + 1, -1))
            if n >= 0 and cost <= len(models):
                index = self._entries.pop(n)
                index.update(models)
            else:
                index = RoomIndex(models, config=config)
            self._entries = [index, *self._entries[: self._size - 1]]
            return index


_INDEXES = _IndexCache()


def index_for(
    models: Mapping[int, RoomModel], *, config: IndexConfig = DEFAULT_CONFIG
) -> RoomIndex:
    """The index :func:`prerank` ranks ``models`` with: one of the few it keeps, updated in
    place to hold exactly these models (only new or changed model objects are computed)."""
    return _INDEXES.get(models, config)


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
    if len(as_points(data_points_xy, name="data_points_xy")) < 2:
        return list(models)[:keep]  # nothing to rank by: the mapping order
    return index_for(models, config=config).rank(data_points_xy, keep=keep)
