"""Compiled loops of the lost-mode index's stages two and three (numba).

Stage two votes every (model point, data anchor) pair of a room under a rotation into a
64 x 64 toroidal translation grid; stage three refines each voted pose twice by rigid least
squares over its nearest-point pairs and counts the data points with a model point within
the match radius. In numpy both built arrays of every pair of every hypothesis (millions of
entries a query) and a k-d tree over every verified room's points; here each hypothesis is
one pass over its room's points with a small vote grid, or over per-room buckets of the
room's points, in compiled code that releases the GIL. The arithmetic is the numpy code's
(float32 vote cells, float64 sums in the same order), so the rankings are the same.

Conventions are those of :mod:`roomrec_core.index`: the rooms' points are concatenated,
``ptr[r]:ptr[r + 1]`` holding room ``r``'s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from roomrec_core.geometry import FloatArray

VOTE_SIDE = 64  # cells a side of the toroidal translation grid
_VOTE_MASK = VOTE_SIDE - 1


@njit(cache=True, nogil=True, error_model="numpy")
def _fullest_cell(
    model_x: np.ndarray,
    model_y: np.ndarray,
    lo: int,
    hi: int,
    rot_x: np.ndarray,
    rot_y: np.ndarray,
    off: np.float32,
    counts: np.ndarray,
) -> tuple[int, int]:
    """Votes and index of the fullest cell (the lowest-numbered on ties, as ``argmax``) of
    points ``lo:hi`` minus the anchors ``(rot_x, rot_y)`` on the grid offset by ``off``."""
    counts[:] = 0
    peak, cell = 0, 0
    for p in range(lo, hi):
        for a in range(len(rot_x)):
            kx = np.int32(model_x[p] - rot_x[a] + off) & _VOTE_MASK
            ky = np.int32(model_y[p] - rot_y[a] + off) & _VOTE_MASK
            c = int((kx << 6) | ky)
            counts[c] += 1
            if counts[c] > peak or (counts[c] == peak and c < cell):
                peak, cell = counts[c], c
    return peak, cell


@njit(cache=True, nogil=True, error_model="numpy")
def vote_poses(
    model_x: np.ndarray,
    model_y: np.ndarray,
    ptr: np.ndarray,
    rot_x: np.ndarray,
    rot_y: np.ndarray,
    offsets: np.ndarray,
    shift: np.float32,
) -> tuple[FloatArray, np.ndarray]:
    """The fullest translation cell of each rotation hypothesis and the mean of its votes.

    Parameters
    ----------
    model_x, model_y, ptr : ndarray
        The rooms' points in vote cells (float32), shifted by ``shift`` cells so that all
        are positive; room ``r``'s are ``ptr[r]:ptr[r + 1]`` (S rooms).
    rot_x, rot_y : ndarray of float32, shape (2S, A)
        The anchors rotated by each hypothesis; hypothesis ``h`` votes in room ``h % S``.
    offsets : ndarray of float32, shape (G,)
        The grids' offsets (a vote ``u`` falls in cell ``int(u + offset) % 64``).
    shift : float32
        The points' shift, taken off the mean.

    Returns
    -------
    trans : ndarray, shape (2S, 2)
        Mean translation (cells) of the votes in the fullest cell of either grid (the first
        grid, and cell, on ties).
    n_in : ndarray of int64, shape (2S,)
        The votes in that cell.
    """
    n_h = rot_x.shape[0]
    n_s = len(ptr) - 1
    trans = np.zeros((n_h, 2))
    n_in = np.zeros(n_h, dtype=np.int64)
    counts = np.zeros(VOTE_SIDE * VOTE_SIDE, dtype=np.int64)
    for h in range(n_h):
        lo, hi = ptr[h % n_s], ptr[h % n_s + 1]
        best_peak, best_cell, best_grid = -1, 0, 0
        for g in range(len(offsets)):
            peak, cell = _fullest_cell(
                model_x, model_y, lo, hi, rot_x[h], rot_y[h], offsets[g], counts
            )
            if peak > best_peak:
                best_peak, best_cell, best_grid = peak, cell, g
        off = offsets[best_grid]
        sx, sy, n = 0.0, 0.0, 0
        for p in range(lo, hi):
            for a in range(rot_x.shape[1]):
                ux = model_x[p] - rot_x[h, a]
                uy = model_y[p] - rot_y[h, a]
                kx = np.int32(ux + off) & _VOTE_MASK
                ky = np.int32(uy + off) & _VOTE_MASK
                if ((kx << 6) | ky) == best_cell:
                    sx += np.float64(ux - shift)
                    sy += np.float64(uy - shift)
                    n += 1
        n_in[h] = n
        trans[h, 0], trans[h, 1] = sx / max(n, 1), sy / max(n, 1)
    return trans, n_in


@njit(cache=True, nogil=True, error_model="numpy")
def _bucket_points(
    px: np.ndarray, py: np.ndarray, ptr: np.ndarray, cell_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each room's points bucketed on a dense ``cell_m`` grid over the room (one cell of
    margin all round), all rooms' grids in one table.

    Returns
    -------
    start : ndarray of int64
        Bucket ``b``'s points are ``order[start[b]:start[b + 1]]``.
    order : ndarray of int64, shape (P,)
        Point indices by bucket.
    frame : ndarray of int64, shape (U, 5)
        Each room's ``x0, y0, width, height, first bucket``: point ``(x, y)`` is in bucket
        ``first + (floor(x / cell) - x0) * height + floor(y / cell) - y0``.
    """
    n_u, n_p = len(ptr) - 1, len(px)
    inv = 1.0 / cell_m
    frame = np.zeros((n_u, 5), dtype=np.int64)
    bucket = np.empty(n_p, dtype=np.int64)
    total = 0
    for r in range(n_u):
        lo, hi = ptr[r], ptr[r + 1]
        frame[r, 4] = total
        if hi == lo:
            continue
        x_lo = x_hi = int(math.floor(px[lo] * inv))
        y_lo = y_hi = int(math.floor(py[lo] * inv))
        for k in range(lo, hi):
            bx, by = int(math.floor(px[k] * inv)), int(math.floor(py[k] * inv))
            x_lo, x_hi = min(x_lo, bx), max(x_hi, bx)
            y_lo, y_hi = min(y_lo, by), max(y_hi, by)
        width, height = x_hi - x_lo + 3, y_hi - y_lo + 3
        frame[r, 0], frame[r, 1], frame[r, 2], frame[r, 3] = x_lo - 1, y_lo - 1, width, height
        for k in range(lo, hi):
            bx = int(math.floor(px[k] * inv)) - (x_lo - 1)
            by = int(math.floor(py[k] * inv)) - (y_lo - 1)
            bucket[k] = total + bx * height + by
        total += width * height
    start = np.zeros(total + 1, dtype=np.int64)
    for k in range(n_p):
        start[bucket[k] + 1] += 1
    for b in range(total):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n_p, dtype=np.int64)
    for k in range(n_p):
        order[fill[bucket[k]]] = k
        fill[bucket[k]] += 1
    return start, order, frame


@njit(cache=True, nogil=True, error_model="numpy")
def _nearest_in_bucket(
    x: float,
    y: float,
    r: int,
    bound: float,
    px: np.ndarray,
    py: np.ndarray,
    start: np.ndarray,
    order: np.ndarray,
    frame: np.ndarray,
    inv: float,
    any_point: bool = False,
) -> int:
    """Index of room ``r``'s point nearest to ``(x, y)`` if closer than ``bound`` (at most
    the bucket size), else -1 (the first of equally near points in bucket order); ``any_point``:
    any point closer than ``bound`` (the first found), for a test of whether there is one."""
    x0, y0, width, height, first = frame[r, 0], frame[r, 1], frame[r, 2], frame[r, 3], frame[r, 4]
    cx = int(math.floor(x * inv)) - x0
    cy = int(math.floor(y * inv)) - y0
    best, best_k = bound * bound, -1
    for ux in range(max(cx - 1, 0), min(cx + 2, width)):
        for uy in range(max(cy - 1, 0), min(cy + 2, height)):
            b = first + ux * height + uy
            for j in range(start[b], start[b + 1]):
                k = order[j]
                d2 = (px[k] - x) ** 2 + (py[k] - y) ** 2
                if d2 < best:
                    best, best_k = d2, k
                    if any_point:
                        return k
    return best_k


@njit(cache=True, nogil=True, error_model="numpy")
def _rigid_step(
    mx: np.ndarray, my: np.ndarray, dx: np.ndarray, dy: np.ndarray, idx: np.ndarray, m: int
) -> None:
    """Move the points ``(mx, my)`` by the rigid transform that best maps the ``m`` pairs
    ``(mx[idx[j]], my[idx[j]]) -> (dx[j], dy[j])`` (unweighted least squares), in place."""
    ms_x = ms_y = md_x = md_y = 0.0
    for j in range(m):
        ms_x += mx[idx[j]]
        ms_y += my[idx[j]]
        md_x += dx[j]
        md_y += dy[j]
    ms_x, ms_y, md_x, md_y = ms_x / m, ms_y / m, md_x / m, md_y / m
    sxx = syy = sxy = syx = 0.0
    for j in range(m):
        scx, scy = mx[idx[j]] - ms_x, my[idx[j]] - ms_y
        dcx, dcy = dx[j] - md_x, dy[j] - md_y
        sxx += scx * dcx
        syy += scy * dcy
        sxy += scx * dcy
        syx += scy * dcx
    a = math.atan2(sxy - syx, sxx + syy)
    ca, sa = math.cos(a), math.sin(a)
    for i in range(len(mx)):
        rx, ry = mx[i] - ms_x, my[i] - ms_y
        mx[i] = ca * rx - sa * ry + md_x
        my[i] = sa * rx + ca * ry + md_y


@njit(cache=True, nogil=True, error_model="numpy")
def verify_shares(
    data_x: np.ndarray,
    data_y: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    ptr: np.ndarray,
    hyp_room: np.ndarray,
    theta: np.ndarray,
    tx: np.ndarray,
    ty: np.ndarray,
    radius_m: float,
) -> FloatArray:
    """Share of the data within ``radius_m`` of a room point at each pose, after two rigid
    least-squares refinements over the nearest-point pairs within ``2 radius_m`` and then
    ``radius_m`` (a pose with fewer than three pairs stays put).

    Parameters
    ----------
    data_x, data_y : ndarray, shape (N,)
        The data, scan frame.
    px, py, ptr : ndarray
        The rooms' points (room ``u``'s are ``ptr[u]:ptr[u + 1]``), room frames.
    hyp_room, theta, tx, ty : ndarray, shape (H,)
        Room (int64) and pose (room from data) of each hypothesis.

    Returns
    -------
    ndarray, shape (H,)
    """
    n_h, n = len(hyp_room), len(data_x)
    cell = 2.0 * radius_m
    inv = 1.0 / cell
    start, order, frame = _bucket_points(px, py, ptr, cell)
    shares = np.zeros(n_h)
    mx, my, dx, dy = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    for h in range(n_h):
        c, s = math.cos(theta[h]), math.sin(theta[h])
        for i in range(n):
            mx[i] = c * data_x[i] - s * data_y[i] + tx[h]
            my[i] = s * data_x[i] + c * data_y[i] + ty[h]
        r = hyp_room[h]
        for bound in (2.0 * radius_m, radius_m):
            m = 0
            for i in range(n):
                k = _nearest_in_bucket(mx[i], my[i], r, bound, px, py, start, order, frame, inv)
                if k >= 0:
                    idx[m] = i
                    dx[m], dy[m] = px[k], py[k]
                    m += 1
            if m >= 3:
                _rigid_step(mx, my, dx, dy, idx, m)
        hit = 0
        for i in range(n):
            k = _nearest_in_bucket(
                mx[i], my[i], r, radius_m, px, py, start, order, frame, inv, True
            )
            hit += k >= 0
        shares[h] = hit / n if n else 0.0
    return shares


@njit(cache=True, nogil=True, error_model="numpy")
def spectrum_products(spectra: np.ndarray, rows: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Stage one's products of stored spectra with the data's, per frequency.

    ``out[i, k, s] = sum_j spectra[rows[i], k, j] * vec[k, s, j]`` (float64 sums), read in
    place from the block of spectra (no gathered copy of the rows).

    Parameters
    ----------
    spectra : ndarray of float32, shape (B, K, 2R)
    rows : ndarray of int64, shape (S,)
    vec : ndarray of float32, shape (K, 2, 2R)

    Returns
    -------
    ndarray of float32, shape (S, K, 2)
    """
    n_k, n_j = vec.shape[0], vec.shape[2]
    out = np.empty((len(rows), n_k, 2), dtype=np.float32)
    for i in range(len(rows)):
        m = rows[i]
        for k in range(n_k):
            re = 0.0
            im = 0.0
            for j in range(n_j):
                x = spectra[m, k, j]
                re += x * vec[k, 0, j]
                im += x * vec[k, 1, j]
            out[i, k, 0] = re
            out[i, k, 1] = im
    return out
