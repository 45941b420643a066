"""The first, sub-linear stage of the lost-mode index: a rotation-invariant descriptor
searched with an approximate nearest-neighbour graph.

Stage one of :mod:`roomrec_core.index` correlates the data's pair-vector spectrum with every
room's over all rotations (about 14 us a room: 1.4 s at 100,000 rooms). This module picks
the few thousand rooms worth that correlation without touching the others.

Descriptor
----------
The pair histogram rotates by a cyclic shift along its direction axis when the points
rotate, so the magnitudes of its Fourier coefficients along direction do not change. By
Parseval and the Cauchy-Schwarz inequality, the inner product of two rooms' magnitude
spectra (frequency ``k`` weighted as the real FFT counts it) bounds their stage-one
correlation at every rotation from above: a room the correlation ranks high is ranked high
here too, while rooms of another shape fall away. The descriptor keeps the lowest
``descriptor_frequencies`` frequencies (where a room's walls and furniture rows put their
energy), sums pairs of adjacent radial bins (a partial view shifts pair lengths a little)
and is scaled to unit length, so the search is by cosine similarity.

Search
------
A ``faiss`` HNSW graph (inner product) holds one descriptor per slot. Removing or replacing
a room marks its graph node dead (the node still routes searches; a selector keeps it out of
the answer); the graph is rebuilt from the live descriptors when the dead outnumber the live.
"""

from __future__ import annotations

import threading

import faiss
import numpy as np
from numpy.typing import NDArray

HNSW_NEIGHBOURS = 32  # graph degree M: recall at a shortlist of thousands needs a dense graph
HNSW_BUILD_EF = 64  # candidates examined when a node is inserted


def invariant_descriptor(
    spectrum: NDArray[np.float32], *, frequencies: int, angle_bins: int
) -> NDArray[np.float32]:
    """The rotation-invariant descriptor of a pair-vector spectrum.

    Parameters
    ----------
    spectrum : ndarray, shape (K, 2R)
        Real then imaginary parts of the square-rooted histogram's real FFT along direction
        (as :func:`roomrec_core.index.spectrum_of` returns), ``K = angle_bins // 2 + 1``.
    frequencies : int
        How many of the lowest frequencies to keep (at most ``K``).
    angle_bins : int
        The histogram's direction bins (for the real FFT's weights).

    Returns
    -------
    ndarray of float32, shape (frequencies * ceil(R / 2),)
        Unit length (zero for an empty histogram).
    """
    n_r = spectrum.shape[1] // 2
    n_k = min(frequencies, spectrum.shape[0])
    re, im = spectrum[:n_k, :n_r], spectrum[:n_k, n_r:]
    mag = np.sqrt(re.astype(np.float64) ** 2 + im.astype(np.float64) ** 2)
    # rfft keeps one of each conjugate pair: the others count twice (not DC nor Nyquist)
    weight = np.full(n_k, 2.0)
    weight[0] = 1.0
    if n_k > angle_bins // 2:
        weight[angle_bins // 2] = 1.0
    mag *= np.sqrt(weight)[:, None]
    if n_r % 2:
        mag = np.concatenate([mag, np.zeros((n_k, 1))], axis=1)
    pooled = mag[:, 0::2] + mag[:, 1::2]
    flat = pooled.ravel()
    norm = float(np.linalg.norm(flat))
    return (flat / norm if norm > 0.0 else flat).astype(np.float32)


class DescriptorSearch:
    """Slots by descriptor similarity: an HNSW graph that takes additions and removals.

    Parameters
    ----------
    dim : int
        Descriptor length.

    Notes
    -----
    Thread-safe; a search sees the graph between two updates.
    """

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self._lock = threading.Lock()
        self._graph = self._new_graph()
        self._slot_of_label = np.empty(0, np.int64)  # -1: dead
        self._label_of_slot: dict[int, int] = {}

    def _new_graph(self) -> faiss.IndexHNSWFlat:
        graph = faiss.IndexHNSWFlat(self.dim, HNSW_NEIGHBOURS, faiss.METRIC_INNER_PRODUCT)
        graph.hnsw.efConstruction = HNSW_BUILD_EF
        return graph

    def __len__(self) -> int:
        return len(self._label_of_slot)

    @property
    def nbytes(self) -> int:
        """Bytes held: the graph's vectors and links (level 0 holds ``2 M`` int32 ids a
        node), and the slot of each node."""
        per_node = 4 * self.dim + HNSW_NEIGHBOURS * 2 * 4
        return self._graph.ntotal * per_node + self._slot_of_label.nbytes

    def put(self, slots: NDArray[np.int64], vectors: NDArray[np.float32]) -> None:
        """Set the descriptors of ``slots`` (S,) to ``vectors`` (S, dim), replacing any held."""
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        vectors = np.ascontiguousarray(vectors, dtype=np.float32).reshape(len(slots), self.dim)
        with self._lock:
            self._kill(slots)
            start = self._graph.ntotal
            self._graph.add(vectors)
            self._slot_of_label = np.concatenate([self._slot_of_label, slots])
            for n, slot in enumerate(slots.tolist()):
                self._label_of_slot[slot] = start + n
            self._compact_if_sparse()

    def drop(self, slots: NDArray[np.int64]) -> None:
        """Forget the descriptors of ``slots`` (those not held are ignored)."""
        with self._lock:
            self._kill(np.asarray(slots, dtype=np.int64).reshape(-1))
            self._compact_if_sparse()

    def _kill(self, slots: NDArray[np.int64]) -> None:
        for slot in slots.tolist():
            label = self._label_of_slot.pop(slot, None)
            if label is not None:
                self._slot_of_label[label] = -1

    def _compact_if_sparse(self) -> None:
        dead = self._graph.ntotal - len(self._label_of_slot)
        if dead <= max(len(self._label_of_slot), 1024):
            return
        live = self._slot_of_label >= 0
        vectors = self._graph.reconstruct_n(0, self._graph.ntotal)[live]
        slots = self._slot_of_label[live]
        self._graph = self._new_graph()
        self._graph.add(vectors)
        self._slot_of_label = slots
        self._label_of_slot = {s: n for n, s in enumerate(slots.tolist())}

    def search(self, vector: NDArray[np.float32], k: int) -> NDArray[np.int64]:
        """The (at most) ``k`` slots whose descriptors are most similar to ``vector``,
        best first (approximately: an HNSW search examining ``k`` candidates; at 10,000 of
        100,000 descriptors on ``bench.campus`` it finds 98 % of the exact 10,000 at 25 ms
        of CPU, where ``2 k`` found 99.6 % at 81 ms, and the own-building room of the same
        28 of 35 queries either way)."""
        query = np.ascontiguousarray(vector, dtype=np.float32).reshape(1, self.dim)
        with self._lock:
            k = min(k, len(self._label_of_slot))
            if k <= 0:
                return np.empty(0, np.int64)
            params = faiss.SearchParametersHNSW()
            params.efSearch = k
            live = self._slot_of_label >= 0
            if not live.all():
                bitmap = np.packbits(live, bitorder="little")
                selector = faiss.IDSelectorBitmap(len(live), faiss.swig_ptr(bitmap))
                params.sel = selector
            _, labels = self._graph.search(query, k, params=params)
            found = labels[0][labels[0] >= 0]
            return self._slot_of_label[found]
