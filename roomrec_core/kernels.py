"""Compiled inner loops of the fit and the alignments (numba).

These are the loops over every data point of every pose hypothesis (or every point pair)
that ``match`` runs thousands of times on arrays of about a hundred points: in numpy each
step is a separate pass with its own temporary arrays, and the call overhead dominates.
Each kernel here is one pass in compiled code that releases the GIL (``nogil``), so several
recognition threads run on several cores.

The kernels take plain contiguous arrays and scalars; the public functions in
:mod:`roomrec_core.fit` and :mod:`roomrec_core.align` unpack their dataclasses and call them.
They are compiled on first use and cached on disk (``cache=True``; ``NUMBA_CACHE_DIR`` moves
the cache when the package directory is read-only); :func:`warm_up` compiles them all ahead.

Grid conventions are :class:`~roomrec_core.fit.ModelLookup`'s: a flat ``row * width + col``
index, truncation towards zero and clipping to the grid (the border cells answer "none").
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from roomrec_core.geometry import FloatArray
from roomrec_core.index_kernels import _bucket_points, _nearest_in_bucket


@njit(cache=True, nogil=True, error_model="numpy")
def _cell(
    mx: float, my: float, ox: float, oy: float, inv_cell: float, width: int, height: int
) -> int:
    col = int((mx - ox) * inv_cell)
    row = int((my - oy) * inv_cell)
    col = min(max(col, 0), width - 1)
    row = min(max(row, 0), height - 1)
    return row * width + col


@njit(cache=True, nogil=True, error_model="numpy")
def refine_poses(
    x: FloatArray,
    y: FloatArray,
    px: FloatArray,
    py: FloatArray,
    weights: FloatArray,
    nearest: np.ndarray,
    ox: float,
    oy: float,
    inv_cell: float,
    width: int,
    height: int,
    poses: FloatArray,
    schedule_m: FloatArray,
    n_shrinking: int,
    tol_m: float,
) -> FloatArray:
    """Correspondences + closed-form weighted rigid fit, iterated from each pose.

    ``x, y`` (N,) data points; ``px, py, weights`` (M,) model points; ``nearest`` the flat
    lookup grid (model point index, -1 for none); ``poses`` (G, 3) the starting poses
    (copied). Iteration ``k`` matches within ``schedule_m[k]``; after the first
    ``n_shrinking`` iterations a pose stops when it moves less than ``tol_m``. A pose with
    matched weight below 3 keeps its previous value for that iteration.
    """
    out = poses.copy()
    n = len(x)
    for g in range(len(out)):
        tx, ty, th = out[g, 0], out[g, 1], out[g, 2]
        for k in range(len(schedule_m)):
            r2 = schedule_m[k] * schedule_m[k]
            c, s = math.cos(th), math.sin(th)
            sw = swx = swy = swqx = swqy = sxx = syy = sxy = syx = 0.0
            for i in range(n):
                mx = c * x[i] - s * y[i] + tx
                my = s * x[i] + c * y[i] + ty
                idx = nearest[_cell(mx, my, ox, oy, inv_cell, width, height)]
                if idx < 0:
                    continue
                qx, qy = px[idx], py[idx]
                ex, ey = qx - mx, qy - my
                if ex * ex + ey * ey >= r2:
                    continue
                w = weights[idx]
                sw += w
                swx += w * x[i]
                swy += w * y[i]
                swqx += w * qx
                swqy += w * qy
                sxx += w * x[i] * qx
                syy += w * y[i] * qy
                sxy += w * x[i] * qy
                syx += w * y[i] * qx
            if sw < 3.0:
                new_tx, new_ty, new_th = tx, ty, th
            else:
                csx, csy = swx / sw, swy / sw
                cdx, cdy = swqx / sw, swqy / sw
                a_xx = sxx - sw * csx * cdx
                a_yy = syy - sw * csy * cdy
                a_xy = sxy - sw * csx * cdy
                a_yx = syx - sw * csy * cdx
                new_th = math.atan2(a_xy - a_yx, a_xx + a_yy)
                cn, sn = math.cos(new_th), math.sin(new_th)
                new_tx = cdx - (cn * csx - sn * csy)
                new_ty = cdy - (sn * csx + cn * csy)
            step = max(abs(new_tx - tx), abs(new_ty - ty), abs(new_th - th))
            tx, ty, th = new_tx, new_ty, new_th
            if k >= n_shrinking and step < tol_m:
                break
        out[g, 0], out[g, 1] = tx, ty
        out[g, 2] = (th + math.pi) % (2 * math.pi) - math.pi
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def count_inliers(
    x: FloatArray,
    y: FloatArray,
    cell_dist_m: np.ndarray,
    ox: float,
    oy: float,
    inv_cell: float,
    width: int,
    height: int,
    poses: FloatArray,
    radius_m: float,
) -> np.ndarray:
    """Data points whose lookup cell is within ``radius_m`` of the model, per pose (G,)."""
    out = np.zeros(len(poses), dtype=np.int64)
    for g in range(len(poses)):
        c, s = math.cos(poses[g, 2]), math.sin(poses[g, 2])
        tx, ty = poses[g, 0], poses[g, 1]
        k = 0
        for i in range(len(x)):
            mx = c * x[i] - s * y[i] + tx
            my = s * x[i] + c * y[i] + ty
            if cell_dist_m[_cell(mx, my, ox, oy, inv_cell, width, height)] < radius_m:
                k += 1
        out[g] = k
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def slide_counts(
    x: FloatArray,
    y: FloatArray,
    cell_dist_m: np.ndarray,
    ox: float,
    oy: float,
    inv_cell: float,
    width: int,
    height: int,
    pose_x: float,
    pose_y: float,
    theta: float,
    offsets_m: FloatArray,
    radius_m: float,
) -> np.ndarray:
    """:func:`count_inliers` of the pose slid by every ``(offsets_m[j], offsets_m[i])``.

    Returns (len(offsets_m) ** 2,) counts, row-major over (dy index i, dx index j), as
    ``np.meshgrid(offsets, offsets)`` ravels.
    """
    n_off = len(offsets_m)
    c, s = math.cos(theta), math.sin(theta)
    out = np.zeros(n_off * n_off, dtype=np.int64)
    for p in range(len(x)):
        rx = c * x[p] - s * y[p] + pose_x
        ry = s * x[p] + c * y[p] + pose_y
        for i in range(n_off):
            row = int((ry + offsets_m[i] - oy) * inv_cell)
            row = min(max(row, 0), height - 1)
            for j in range(n_off):
                col = int((rx + offsets_m[j] - ox) * inv_cell)
                col = min(max(col, 0), width - 1)
                if cell_dist_m[row * width + col] < radius_m:
                    out[i * n_off + j] += 1
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def pair_line_votes(
    x: FloatArray, y: FloatArray, min_pair_distance_m: float, n_angles: int, rho_bin_m: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Hough votes of the lines through all point pairs ``i < j`` at least
    ``min_pair_distance_m`` apart.

    A pair's line has direction ``phi`` in [0, pi) and offset ``rho = -x_i sin(phi) +
    y_i cos(phi)``; it votes for bucket ``a * r_span + (r - r_off)`` with ``a`` the angle bin
    (``n_angles`` over pi) and ``r = floor(rho / rho_bin_m)``, ``r_off`` the smallest ``r``
    (at most 0) and ``r_span`` the range of ``r`` (at least up to 0).

    Returns the votes per bucket and the sums of ``phi`` and ``rho`` per bucket.
    """
    n = len(x)
    n_pairs = n * (n - 1) // 2
    a_bin = np.empty(n_pairs, dtype=np.int64)
    r_bin = np.empty(n_pairs, dtype=np.int64)
    phis = np.empty(n_pairs)
    rhos = np.empty(n_pairs)
    d2_min = min_pair_distance_m * min_pair_distance_m
    width = math.pi / n_angles
    m = 0
    r_lo, r_hi = 0, 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = x[j] - x[i], y[j] - y[i]
            if dx * dx + dy * dy < d2_min:
                continue
            phi = math.atan2(dy, dx)
            d = math.sqrt(dx * dx + dy * dy)
            if phi < 0.0 or phi >= math.pi:  # the same line, direction turned into [0, pi)
                phi = phi + math.pi if phi < 0.0 else phi - math.pi
                dx, dy = -dx, -dy
            # the unit normal (-sin(phi), cos(phi)) is (-dy, dx) / d
            rho = (-x[i] * dy + y[i] * dx) / d
            a = min(int(phi / width), n_angles - 1)
            r = int(math.floor(rho / rho_bin_m))
            r_lo, r_hi = min(r_lo, r), max(r_hi, r)
            a_bin[m], r_bin[m], phis[m], rhos[m] = a, r, phi, rho
            m += 1
    r_span = r_hi - r_lo + 1
    votes = np.zeros(n_angles * r_span, dtype=np.int64)
    sum_phi = np.zeros(n_angles * r_span)
    sum_rho = np.zeros(n_angles * r_span)
    for k in range(m):
        key = a_bin[k] * r_span + (r_bin[k] - r_lo)
        votes[key] += 1
        sum_phi[key] += phis[k]
        sum_rho[key] += rhos[k]
    return votes, sum_phi, sum_rho


@njit(cache=True, nogil=True, error_model="numpy")
def band_line_fits(
    x: FloatArray, y: FloatArray, phi: FloatArray, rho: FloatArray, inlier_m: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Total least-squares refit of each line ``(phi[b], rho[b])`` to the points within
    ``inlier_m`` of it.

    Returns the number of such points (B,), their centroid (B, 2) and the fitted direction
    in [0, pi) (B,); a band with no point has centroid (0, 0) and direction 0.
    """
    n_lines = len(phi)
    count = np.zeros(n_lines, dtype=np.int64)
    centre = np.zeros((n_lines, 2))
    angle = np.zeros(n_lines)
    for b in range(n_lines):
        sn, cs = math.sin(phi[b]), math.cos(phi[b])
        k = 0
        sx = sy = 0.0
        for i in range(len(x)):
            if abs(-x[i] * sn + y[i] * cs - rho[b]) < inlier_m:
                k += 1
                sx += x[i]
                sy += y[i]
        if k == 0:
            continue
        cx, cy = sx / k, sy / k
        vxx = vyy = vxy = 0.0
        for i in range(len(x)):
            if abs(-x[i] * sn + y[i] * cs - rho[b]) < inlier_m:
                dx, dy = x[i] - cx, y[i] - cy
                vxx += dx * dx
                vyy += dy * dy
                vxy += dx * dy
        count[b] = k
        centre[b, 0], centre[b, 1] = cx, cy
        angle[b] = (0.5 * math.atan2(2 * vxy, vxx - vyy)) % math.pi
    return count, centre, angle


@njit(cache=True, nogil=True, error_model="numpy")
def translation_votes(
    mx: FloatArray,
    my: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    rotations_rad: FloatArray,
    bin_m: float,
    peaks_per_rotation: int,
) -> FloatArray:
    """For each rotation, the translations most (model point, rotated data point) pairs
    vote for on a ``bin_m`` grid, each refined to the mean vote of its 3x3 bins.

    Returns (R * peaks_per_rotation, 3) poses ``(x, y, theta)``; peaks are taken by
    decreasing votes, ties by the lowest bin (row-major), one bin once.
    """
    n_rot, n_m, n_d = len(rotations_rad), len(mx), len(dx)
    n_v = n_m * n_d
    inv = 1.0 / bin_m
    tx = np.empty((n_rot, n_v))
    ty = np.empty((n_rot, n_v))
    ix = np.empty((n_rot, n_v), dtype=np.int64)
    iy = np.empty((n_rot, n_v), dtype=np.int64)
    for r in range(n_rot):
        c, s = math.cos(rotations_rad[r]), math.sin(rotations_rad[r])
        for j in range(n_d):
            rdx = c * dx[j] - s * dy[j]
            rdy = s * dx[j] + c * dy[j]
            for i in range(n_m):
                v = i * n_d + j
                tx[r, v], ty[r, v] = mx[i] - rdx, my[i] - rdy
                ix[r, v] = int(math.floor(tx[r, v] * inv))
                iy[r, v] = int(math.floor(ty[r, v] * inv))
    x0, y0 = ix.min() - 1, iy.min() - 1
    w = ix.max() - x0 + 2
    grid = np.zeros((iy.max() - y0 + 2) * w, dtype=np.int64)
    out = np.empty((n_rot * peaks_per_rotation, 3))
    for r in range(n_rot):
        keys = (iy[r] - y0) * w + (ix[r] - x0)
        for v in range(n_v):
            grid[keys[v]] += 1
        theta = (rotations_rad[r] + math.pi) % (2 * math.pi) - math.pi
        for p in range(peaks_per_rotation):
            best, best_key = 0, -1
            for v in range(n_v):
                k = keys[v]
                if grid[k] > best or (grid[k] == best and best > 0 and k < best_key):
                    best, best_key = grid[k], k
            q = r * peaks_per_rotation + p
            if best_key < 0:  # fewer voted bins than peaks: repeat the last one
                out[q] = out[q - 1]
                continue
            row, col = best_key // w, best_key % w
            grid[best_key] = 0  # taken: the next peak is another bin
            sx = sy = 0.0
            n_near = 0
            for v in range(n_v):
                if abs(iy[r, v] - y0 - row) <= 1 and abs(ix[r, v] - x0 - col) <= 1:
                    sx += tx[r, v]
                    sy += ty[r, v]
                    n_near += 1
            out[q, 0], out[q, 1], out[q, 2] = sx / n_near, sy / n_near, theta
        for v in range(n_v):
            grid[keys[v]] = 0
    return out


def warm_up() -> None:
    """Compile (or load from the disk cache) every kernel on a tiny input."""
    x = np.array([0.0, 1.0, 2.0, 0.0])
    y = np.array([0.0, 0.0, 1.0, 2.0])
    nearest = np.array([-1, 0, 1, -1, 2, 3, -1, -1, -1], dtype=np.int32)
    dist = np.array([np.inf, 0.1, 0.1, np.inf, 0.1, 0.1, np.inf, np.inf, np.inf], np.float32)
    poses = np.zeros((2, 3))
    refine_poses(x, y, x, y, np.ones(4), nearest, 0.0, 0.0, 1.0, 3, 3, poses, np.ones(2), 1, 1e-3)
    count_inliers(x, y, dist, 0.0, 0.0, 1.0, 3, 3, poses, 0.3)
    slide_counts(x, y, dist, 0.0, 0.0, 1.0, 3, 3, 0.0, 0.0, 0.0, np.zeros(2), 0.3)
    pair_line_votes(x, y, 0.5, 60, 0.3)
    band_line_fits(x, y, np.zeros(2), np.zeros(2), 0.2)
    translation_votes(x, y, x, y, np.zeros(2), 0.4, 2)
    nearest_within(x, y, x, y, 0.5)
    line_pairs(np.array([0.0, 1.0]), np.zeros((2, 2)), 0.3)
    pair_counts(x, y, 0.45, 9.0, 0.2, 43, 72)
    _warm_up_paths()


def _warm_up_paths() -> None:
    """Run recognition and the duplicate search once on a small known room, so that every
    kernel is compiled for the argument types those paths pass (a kernel called with other
    types compiles again, seconds, on the first scan); a merge uses no other kernel."""
    # imported here: these modules import this one
    from roomrec_core.duplicates import find_duplicates
    from roomrec_core.geometry import Pose2
    from roomrec_core.model import RoomModel
    from roomrec_core.recognize import decide, match

    rng = np.random.default_rng(0)
    room = rng.uniform([0.0, 0.0], [10.0, 7.0], size=(150, 2))
    data = Pose2(1.2, 0.4, 0.5).inverse().apply(room[:120])
    models = {1: RoomModel.from_points(room)}
    # more rooms than decide fits exactly, so that the index's ranking stages (their
    # kernels in ``index_kernels``) run too
    for rid in range(2, 12):
        models[rid] = RoomModel.from_points(rng.uniform([0.0, 0.0], [10.0, 7.0], size=(150, 2)))
    decide(models, data)
    match(models[1], data)
    find_duplicates(models)


@njit(cache=True, nogil=True, error_model="numpy")
def nearest_within(
    qx: FloatArray, qy: FloatArray, rx: FloatArray, ry: FloatArray, radius_m: float
) -> tuple[FloatArray, np.ndarray]:
    """Exact nearest reference point of each query point, if closer than ``radius_m``.

    The reference points are bucketed on a ``radius_m`` grid (sorted bucket keys), so each
    query looks at the 3x3 buckets around its own. Returns the distance (``inf`` for none)
    and the reference index (-1 for none) per query point, as ``cKDTree.query`` with
    ``distance_upper_bound`` does.
    """
    n_q, n_r = len(qx), len(rx)
    dist = np.full(n_q, np.inf)
    index = np.full(n_q, -1, dtype=np.int64)
    if n_r == 0:
        return dist, index
    inv = 1.0 / radius_m
    bx = np.empty(n_r, dtype=np.int64)
    by = np.empty(n_r, dtype=np.int64)
    for k in range(n_r):
        bx[k] = int(math.floor(rx[k] * inv))
        by[k] = int(math.floor(ry[k] * inv))
    x0, y0 = bx.min() - 1, by.min() - 1
    span = by.max() - y0 + 2
    keys = (bx - x0) * span + (by - y0)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    r2 = radius_m * radius_m
    for i in range(n_q):
        cx = int(math.floor(qx[i] * inv)) - x0
        cy = int(math.floor(qy[i] * inv)) - y0
        best, best_k = r2, -1
        for ddx in range(-1, 2):
            for ddy in range(-1, 2):
                ux, uy = cx + ddx, cy + ddy
                if ux < 0 or uy < 0 or uy >= span:
                    continue
                key = ux * span + uy
                lo = np.searchsorted(sorted_keys, key)
                while lo < n_r and sorted_keys[lo] == key:
                    k = order[lo]
                    d2 = (rx[k] - qx[i]) ** 2 + (ry[k] - qy[i]) ** 2
                    if d2 < best:
                        best, best_k = d2, k
                    lo += 1
        if best_k >= 0:
            dist[i] = math.sqrt(best)
            index[i] = best_k
    return dist, index


@njit(cache=True, nogil=True, error_model="numpy")
def polish_pose(
    x: FloatArray,
    y: FloatArray,
    px: FloatArray,
    py: FloatArray,
    weights: FloatArray,
    pose: FloatArray,
    radius_m: float,
    iterations: int,
) -> FloatArray:
    """Exact correspondences (:func:`nearest_within`) + weighted rigid fit, iterated.

    Stops after ``iterations``, when fewer than 3 points match, or when the pose moves less
    than 1e-7. Returns the pose (3,), angle not wrapped.
    """
    tx, ty, th = pose[0], pose[1], pose[2]
    n = len(x)
    mx = np.empty(n)
    my = np.empty(n)
    for _ in range(iterations):
        c, s = math.cos(th), math.sin(th)
        for i in range(n):
            mx[i] = c * x[i] - s * y[i] + tx
            my[i] = s * x[i] + c * y[i] + ty
        _, idx = nearest_within(mx, my, px, py, radius_m)
        matched = 0
        sw = swx = swy = swqx = swqy = 0.0
        for i in range(n):
            if idx[i] >= 0:
                matched += 1
                w = weights[idx[i]]
                sw += w
                swx += w * x[i]
                swy += w * y[i]
                swqx += w * px[idx[i]]
                swqy += w * py[idx[i]]
        if matched < 3 or sw <= 0:
            break
        csx, csy, cdx, cdy = swx / sw, swy / sw, swqx / sw, swqy / sw
        a_xx = a_yy = a_xy = a_yx = 0.0
        for i in range(n):
            if idx[i] >= 0:
                w = weights[idx[i]]
                ax, ay = x[i] - csx, y[i] - csy
                bx, by = px[idx[i]] - cdx, py[idx[i]] - cdy
                a_xx += w * ax * bx
                a_yy += w * ay * by
                a_xy += w * ax * by
                a_yx += w * ay * bx
        new_th = math.atan2(a_xy - a_yx, a_xx + a_yy)
        cn, sn = math.cos(new_th), math.sin(new_th)
        new_tx = cdx - (cn * csx - sn * csy)
        new_ty = cdy - (sn * csx + cn * csy)
        step = max(abs(new_tx - tx), abs(new_ty - ty), abs(new_th - th))
        tx, ty, th = new_tx, new_ty, new_th
        if step < 1e-7:
            break
    out = np.empty(3)
    out[0], out[1], out[2] = tx, ty, th
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def fit_quality(
    x: FloatArray,
    y: FloatArray,
    px: FloatArray,
    py: FloatArray,
    pose_x: float,
    pose_y: float,
    theta: float,
    radius_m: float,
) -> tuple[int, int, float]:
    """The memo's quality of one pose, exact: data points with a model point within
    ``radius_m``, model points with a (moved) data point within it, and the sum of the
    latter's squared distances."""
    c, s = math.cos(theta), math.sin(theta)
    n = len(x)
    mx = np.empty(n)
    my = np.empty(n)
    for i in range(n):
        mx[i] = c * x[i] - s * y[i] + pose_x
        my[i] = s * x[i] + c * y[i] + pose_y
    d_data, _ = nearest_within(mx, my, px, py, radius_m)
    d_model, _ = nearest_within(px, py, mx, my, radius_m)
    matched_data = 0
    for i in range(n):
        if d_data[i] < np.inf:
            matched_data += 1
    matched_model = 0
    sq = 0.0
    for k in range(len(px)):
        if d_model[k] < np.inf:
            matched_model += 1
            sq += d_model[k] * d_model[k]
    return matched_data, matched_model, sq


@njit(cache=True, nogil=True, error_model="numpy")
def nearest_grid(
    px: FloatArray,
    py: FloatArray,
    ox: float,
    oy: float,
    cell_m: float,
    width: int,
    height: int,
    bound_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """For every cell centre of a grid, the nearest point closer than ``bound_m``.

    Cell ``(row, col)`` has its centre at ``(ox + (col + 0.5) cell_m, oy + (row + 0.5)
    cell_m)``. Each point visits the cells within ``bound_m`` of it. Returns the point index
    (int32, -1 for none) and the distance (float32, ``inf`` for none), shape (height, width).
    """
    best = np.full((height, width), np.inf)
    index = np.full((height, width), -1, dtype=np.int32)
    reach = int(math.ceil(bound_m / cell_m)) + 1
    b2 = bound_m * bound_m
    for k in range(len(px)):
        c0 = int(math.floor((px[k] - ox) / cell_m))
        r0 = int(math.floor((py[k] - oy) / cell_m))
        for r in range(max(r0 - reach, 0), min(r0 + reach + 1, height)):
            cy = oy + (r + 0.5) * cell_m - py[k]
            for c in range(max(c0 - reach, 0), min(c0 + reach + 1, width)):
                cx = ox + (c + 0.5) * cell_m - px[k]
                d2 = cx * cx + cy * cy
                if d2 < b2 and d2 < best[r, c]:
                    best[r, c] = d2
                    index[r, c] = k
    return index, np.sqrt(best).astype(np.float32)


@njit(cache=True, nogil=True, error_model="numpy")
def line_pairs(
    angle_rad: FloatArray, anchor_xy: FloatArray, min_angle_rad: float
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Pairs ``a < b`` (row-major) of lines at more than ``min_angle_rad``: the pair indices
    (P, 2), the directed angle from ``a`` to ``b`` modulo pi (P,), the intersections (P, 2)."""
    n = len(angle_rad)
    n_max = n * (n - 1) // 2
    pairs = np.empty((n_max, 2), dtype=np.int64)
    rel = np.empty(n_max)
    corner = np.empty((n_max, 2))
    m = 0
    for a in range(n):
        for b in range(a + 1, n):
            r = (angle_rad[b] - angle_rad[a]) % math.pi
            if min(r, math.pi - r) <= min_angle_rad:
                continue
            uax, uay = math.cos(angle_rad[a]), math.sin(angle_rad[a])
            ubx, uby = math.cos(angle_rad[b]), math.sin(angle_rad[b])
            cross = uax * uby - uay * ubx
            dx = anchor_xy[b, 0] - anchor_xy[a, 0]
            dy = anchor_xy[b, 1] - anchor_xy[a, 1]
            s = (dx * uby - dy * ubx) / cross
            pairs[m, 0], pairs[m, 1] = a, b
            rel[m] = r
            corner[m, 0] = anchor_xy[a, 0] + s * uax
            corner[m, 1] = anchor_xy[a, 1] + s * uay
            m += 1
    return pairs[:m], rel[:m], corner[:m]


@njit(cache=True, nogil=True, error_model="numpy")
def line_pair_alignments(
    m_angle: FloatArray,
    m_anchor: FloatArray,
    d_angle: FloatArray,
    d_anchor: FloatArray,
    min_pair_angle_rad: float,
    angle_tolerance_rad: float,
) -> tuple[FloatArray, FloatArray]:
    """Poses (G, 3) aligning data line pairs onto model line pairs whose angles agree, and
    each pair's distance from a right angle (G,); see
    :func:`roomrec_core.align.line_pair_guesses`.

    Order: model pair order as is, then swapped; within each, the rotation and then the
    rotation plus pi; within each, data pairs (outer) by model pairs (inner).
    """
    mp, m_rel, m_corner = line_pairs(m_angle, m_anchor, min_pair_angle_rad)
    dp, d_rel, d_corner = line_pairs(d_angle, d_anchor, min_pair_angle_rad)
    n_m, n_d = len(mp), len(dp)
    poses = np.empty((4 * n_m * n_d, 3))
    err = np.empty(4 * n_m * n_d)
    g = 0
    for swapped in range(2):
        for flip in range(2):
            for di in range(n_d):
                pair_angle = min(d_rel[di], math.pi - d_rel[di])
                for mi in range(n_m):
                    m_dir = (math.pi - m_rel[mi]) % math.pi if swapped else m_rel[mi]
                    diff = abs(d_rel[di] - m_dir)
                    if min(diff, math.pi - diff) > angle_tolerance_rad:
                        continue
                    m_first = mp[mi, 1] if swapped else mp[mi, 0]
                    m_second = mp[mi, 0] if swapped else mp[mi, 1]
                    th1 = m_angle[m_first] - d_angle[dp[di, 0]]
                    th2 = m_angle[m_second] - d_angle[dp[di, 1]]
                    # the two rotation estimates averaged modulo pi
                    delta = (th2 - th1 + math.pi / 2) % math.pi - math.pi / 2
                    th = th1 + delta / 2 + (math.pi if flip else 0.0)
                    c, s = math.cos(th), math.sin(th)
                    poses[g, 0] = m_corner[mi, 0] - (c * d_corner[di, 0] - s * d_corner[di, 1])
                    poses[g, 1] = m_corner[mi, 1] - (s * d_corner[di, 0] + c * d_corner[di, 1])
                    poses[g, 2] = (th + math.pi) % (2 * math.pi) - math.pi
                    err[g] = abs(pair_angle - math.pi / 2)
                    g += 1
    return poses[:g], err[:g]


@njit(cache=True, nogil=True, error_model="numpy")
def rotation_peaks(
    m_angle: FloatArray,
    m_votes: FloatArray,
    d_angle: FloatArray,
    d_votes: FloatArray,
    n_rotations: int,
    bin_rad: float,
) -> FloatArray:
    """The rotations (mod pi) most model/data line direction pairs vote for; see
    :func:`roomrec_core.align.rotation_candidates`."""
    n_m, n_d = len(m_angle), len(d_angle)
    n_bins = int(round(math.pi / bin_rad))
    width = math.pi / n_bins
    diff = np.empty(n_m * n_d)
    w = np.empty(n_m * n_d)
    hist = np.zeros(n_bins)
    for i in range(n_m):
        for j in range(n_d):
            k = i * n_d + j
            diff[k] = (m_angle[i] - d_angle[j]) % math.pi
            w[k] = math.sqrt(m_votes[i] * d_votes[j])
            hist[min(int(diff[k] / width), n_bins - 1)] += w[k]
    smooth = np.empty(n_bins)
    for k in range(n_bins):
        smooth[k] = hist[k] + hist[(k - 1) % n_bins] + hist[(k + 1) % n_bins]
    out = np.empty(n_rotations)
    n_out = 0
    for k in np.argsort(-smooth, kind="mergesort"):
        if smooth[k] <= 0 or n_out == n_rotations:
            break
        centre = (k + 0.5) * width
        taken = False
        for o in range(n_out):
            if abs((2 * (centre - out[o]) + math.pi) % (2 * math.pi) - math.pi) / 2 < 3 * bin_rad:
                taken = True
        if taken:
            continue
        sw = swo = 0.0
        for q in range(n_m * n_d):
            off = (diff[q] - centre + math.pi / 2) % math.pi - math.pi / 2
            if abs(off) < 1.5 * bin_rad:
                sw += w[q]
                swo += w[q] * off
        out[n_out] = centre + swo / sw
        n_out += 1
    return out[:n_out]


@njit(cache=True, nogil=True, error_model="numpy")
def pair_counts(
    x: FloatArray,
    y: FloatArray,
    min_pair_m: float,
    max_pair_m: float,
    pair_bin_m: float,
    n_r: int,
    n_a: int,
) -> FloatArray:
    """Bilinear soft counts of the point pairs by length and direction (mod pi), flat
    ``(n_r * n_a,)``: the loop of :func:`roomrec_core.index.pair_histogram`. Radial bins
    clamp at the ends, direction bins wrap. Pairs ``i < j`` in ``np.triu_indices`` order,
    each of the four bilinear corners summed apart and the four sums added at the end."""
    n = len(x)
    a_bin = math.pi / n_a
    part = np.zeros((4, n_r * n_a))
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = x[j] - x[i], y[j] - y[i]
            r = math.hypot(dx, dy)
            if r < min_pair_m or r >= max_pair_m:
                continue
            phi = math.atan2(dy, dx)
            if phi < 0.0:
                phi += math.pi
            if phi >= math.pi:
                phi -= math.pi
            fr = (r - min_pair_m) / pair_bin_m - 0.5
            fa = phi / a_bin - 0.5
            fr0, fa0 = math.floor(fr), math.floor(fa)
            wr1, wa1 = fr - fr0, fa - fa0
            r_lo = min(max(int(fr0), 0), n_r - 1)
            r_hi = min(max(int(fr0) + 1, 0), n_r - 1)
            a_lo = int(fa0) % n_a
            a_hi = (int(fa0) + 1) % n_a
            part[0, r_lo * n_a + a_lo] += (1.0 - wr1) * (1.0 - wa1)
            part[1, r_lo * n_a + a_hi] += (1.0 - wr1) * wa1
            part[2, r_hi * n_a + a_lo] += wr1 * (1.0 - wa1)
            part[3, r_hi * n_a + a_hi] += wr1 * wa1
    hist = np.zeros(n_r * n_a)
    for c in range(4):
        hist += part[c]
    return hist


@njit(cache=True, nogil=True, error_model="numpy")
def _share_at(
    x: FloatArray,
    y: FloatArray,
    px: FloatArray,
    py: FloatArray,
    lookup: tuple[np.ndarray, np.ndarray, float, float, float, int, int],
    buckets: tuple[np.ndarray, np.ndarray, np.ndarray],
    pose: tuple[float, float, float],
    radius_m: float,
    at_least: int,
) -> tuple[int, float]:
    """Data points (moved by ``pose``) with a model point closer than ``radius_m`` (exactly
    :func:`fit_quality`'s ``matched_data``), and the sum of their squared distances to the
    model point nearest their lookup cell's centre (a tie-breaker); ``(-1, inf)`` as soon
    as fewer than ``at_least`` can match.

    A point whose lookup cell lies wholly inside (or outside) the radius of the cell
    centre's nearest model point is decided by the cell; only cells across the radius look
    at the model points of the surrounding ``buckets`` (:func:`index_kernels._bucket_points`
    of the model as one room, ``radius_m`` buckets).
    """
    dist, nearest, ox, oy, inv_cell, width, height = lookup
    start, order, frame = buckets
    half_diag = 0.7072 / inv_cell  # a cell's half diagonal, rounded up
    inv = 1.0 / radius_m
    c, s = math.cos(pose[2]), math.sin(pose[2])
    count = 0
    sq = 0.0
    spare = len(x) - at_least  # misses allowed
    for i in range(len(x)):
        if i - count > spare:
            return -1, np.inf
        mx = c * x[i] - s * y[i] + pose[0]
        my = s * x[i] + c * y[i] + pose[1]
        cell = _cell(mx, my, ox, oy, inv_cell, width, height)
        d_cell = dist[cell]
        if d_cell - half_diag >= radius_m:
            continue
        if (
            d_cell + half_diag >= radius_m
            and _nearest_in_bucket(mx, my, 0, radius_m, px, py, start, order, frame, inv, True) < 0
        ):
            continue
        k = nearest[cell]
        count += 1
        sq += (px[k] - mx) ** 2 + (py[k] - my) ** 2
    return count, sq


@njit(cache=True, nogil=True, error_model="numpy")
def share_search(
    x: FloatArray,
    y: FloatArray,
    px: FloatArray,
    py: FloatArray,
    lookup: tuple[np.ndarray, np.ndarray, float, float, float, int, int],
    pose: FloatArray,
    radius_m: float,
    steps_m: FloatArray,
    steps_rad: FloatArray,
    half_steps: int,
    max_moves: int,
    bound_m: float,
    bound_rad: float,
) -> tuple[FloatArray, int]:
    """Pattern search for the pose matching the most data points (:func:`_share_at`).

    ``lookup`` is a :class:`~roomrec_core.fit.ModelLookup`'s ``cell_dist_m`` and
    ``nearest`` (flat) and grid geometry. At each scale ``(steps_m[k], steps_rad[k])``,
    every pose of the ``(2 half_steps + 1)^3`` lattice around the current one is evaluated;
    the search moves to the best one (most matched data points, then the least sum of
    squared distances) while that improves, at most ``max_moves`` times, then goes to the
    next (finer) scale. Poses farther from ``pose`` than ``bound_m`` in x or y, or
    ``bound_rad`` in angle, are not considered. Returns the pose (3,), angle not wrapped,
    and its matched count.
    """
    buckets = _bucket_points(px, py, np.array([0, len(px)], dtype=np.int64), radius_m)
    tx, ty, th = pose[0], pose[1], pose[2]
    best_n, best_sq = _share_at(x, y, px, py, lookup, buckets, (tx, ty, th), radius_m, 0)
    for level in range(len(steps_m)):
        dm, dr = steps_m[level], steps_rad[level]
        for _ in range(max_moves):
            cx, cy, ct = tx, ty, th
            moved = False
            for a in range(-half_steps, half_steps + 1):
                for i in range(-half_steps, half_steps + 1):
                    for j in range(-half_steps, half_steps + 1):
                        if a == 0 and i == 0 and j == 0:
                            continue
                        q = (cx + j * dm, cy + i * dm, ct + a * dr)
                        if (
                            abs(q[0] - pose[0]) > bound_m
                            or abs(q[1] - pose[1]) > bound_m
                            or abs(q[2] - pose[2]) > bound_rad
                        ):
                            continue
                        n, sq = _share_at(x, y, px, py, lookup, buckets, q, radius_m, best_n)
                        if n > best_n or (n == best_n and sq < best_sq - 1e-12):
                            best_n, best_sq = n, sq
                            tx, ty, th = q
                            moved = True
            if not moved:
                break
    out = np.empty(3)
    out[0], out[1], out[2] = tx, ty, th
    return out, best_n


@njit(cache=True, nogil=True, error_model="numpy")
def _share_bound(
    x: FloatArray,
    y: FloatArray,
    spread: FloatArray,
    lookup: tuple[np.ndarray, np.ndarray, float, float, float, int, int],
    model: tuple[FloatArray, FloatArray, np.ndarray, np.ndarray, np.ndarray, float],
    pose: tuple[float, float, float],
    radius_m: float,
    far_m: float,
    reach_m: float,
    turn_rad: float,
    above: int,
) -> int:
    """An upper bound on the data points any pose of a box can match: those with a model
    point closer than ``radius_m`` plus how far the box can move them (``reach_m`` of
    translation, ``turn_rad`` of rotation about the data centroid, ``spread`` their
    distances from it), at the box centre ``pose``; ``-1`` as soon as it cannot exceed
    ``above``. The lookup cell decides unless the reach crosses it; then ``model``'s
    buckets (points, bucket table, bucket size) give the exact distance when the reach is
    within a bucket, else the point counts. A point in a cell the lookup answers ``inf``
    for is at least ``far_m`` from every model point (the lookup's reach)."""
    dist, _, ox, oy, inv_cell, width, height = lookup
    px, py, start, order, frame, bucket_m = model
    half_diag = 0.7072 / inv_cell  # a cell's half diagonal, rounded up
    c, s = math.cos(pose[2]), math.sin(pose[2])
    turn = 2.0 * math.sin(0.5 * turn_rad)  # the chord a unit spread moves by
    inv = 1.0 / bucket_m
    count = 0
    for i in range(len(x)):
        if count + len(x) - i <= above:
            return -1
        mx = c * x[i] - s * y[i] + pose[0]
        my = s * x[i] + c * y[i] + pose[1]
        d = dist[_cell(mx, my, ox, oy, inv_cell, width, height)]
        reach = radius_m + reach_m + spread[i] * turn
        if math.isinf(d):
            if far_m < reach:
                count += 1
            continue
        if d - half_diag >= reach:
            continue
        if (
            d + half_diag >= reach
            and reach <= bucket_m
            and _nearest_in_bucket(mx, my, 0, reach, px, py, start, order, frame, inv, True) < 0
        ):
            continue
        count += 1
    return count


@njit(cache=True, nogil=True, error_model="numpy")
def share_optimum(
    x: FloatArray,
    y: FloatArray,
    px: FloatArray,
    py: FloatArray,
    lookup: tuple[np.ndarray, np.ndarray, float, float, float, int, int],
    pose: FloatArray,
    radius_m: float,
    far_m: float,
    half_m: float,
    half_rad: float,
    resolution_m: float,
    max_boxes: int,
) -> tuple[FloatArray, int]:
    """The pose of a box around ``pose`` that matches the most data points (:func:`_share_at`),
    by branch and bound over the box (as Breuel's RAST does for its match counts).

    The box is ``half_m`` of translation of the data centroid either way in x and y and
    ``half_rad`` of rotation about it. Boxes are taken best bound first; each is halved
    along the axes that move the data most (a translation half-width ``a`` moves a point
    up to ``sqrt(2) a``, a rotation half-width ``b`` up to the farthest data point's spread
    times ``b``). Each half whose bound (:func:`_share_bound`) exceeds the best count so
    far has its centre counted exactly, and is kept for halving unless it moves no point
    more than ``resolution_m``. The search ends when no box left can beat the best count
    (that count is then the box's optimum, to the resolution), or after ``max_boxes``
    boxes halved. ``far_m``: the lookup's reach (see :func:`_share_bound`). Returns the
    pose (3,), angle not wrapped, and its count, never below the count at ``pose``.
    """
    n = len(x)
    one = np.array([0, len(px)], dtype=np.int64)
    buckets = _bucket_points(px, py, one, radius_m)
    wide = _bucket_points(px, py, one, 2.0 * radius_m)
    model = (px, py, wide[0], wide[1], wide[2], 2.0 * radius_m)
    gx, gy = np.mean(x), np.mean(y)
    # data about its centroid; a box centre (u, v, t) is the pose (R(t) g is the centroid)
    rx, ry = x - gx, y - gy
    spread = np.sqrt(rx * rx + ry * ry)
    far = np.max(spread) if n else 0.0
    c0, s0 = math.cos(pose[2]), math.sin(pose[2])
    u0, v0 = pose[0] + c0 * gx - s0 * gy, pose[1] + s0 * gx + c0 * gy
    best_n, _ = _share_at(rx, ry, px, py, lookup, buckets, (u0, v0, pose[2]), radius_m, 0)
    bu, bv, bt = u0, v0, pose[2]
    box = np.empty((256, 5))  # boxes (centre, half-widths), grown as needed
    box[0] = (u0, v0, pose[2], half_m, half_rad)
    heap = [(-n - 1, 0)]
    used, taken = 1, 0
    while heap and taken < max_boxes:
        neg, k = heapq.heappop(heap)
        if -neg <= best_n:
            break
        taken += 1
        u, v, t, a, b = box[k]
        move_t, move_r = 1.4143 * a, far * b
        split_t = move_t >= 0.5 * move_r
        split_r = move_r >= 0.5 * move_t
        a2 = 0.5 * a if split_t else a
        b2 = 0.5 * b if split_r else b
        n_t, n_r = (2 if split_t else 1), (2 if split_r else 1)
        for iu in range(n_t):
            for iv in range(n_t):
                for it in range(n_r):
                    q = (
                        u + (2 * iu - 1) * a2 if split_t else u,
                        v + (2 * iv - 1) * a2 if split_t else v,
                        t + (2 * it - 1) * b2 if split_r else t,
                    )
                    # the centre matches no more than the box's bound
                    ub = _share_bound(
                        rx,
                        ry,
                        spread,
                        lookup,
                        model,
                        q,
                        radius_m,
                        far_m,
                        1.4143 * a2,
                        b2,
                        best_n,
                    )
                    if ub <= best_n:
                        continue
                    m, _ = _share_at(rx, ry, px, py, lookup, buckets, q, radius_m, best_n + 1)
                    if m > best_n:
                        best_n, bu, bv, bt = m, q[0], q[1], q[2]
                    leaf = 1.4143 * a2 + far * b2 <= resolution_m
                    if not leaf and ub > best_n:
                        if used == len(box):
                            box = np.concatenate((box, np.empty_like(box)))
                        box[used] = (q[0], q[1], q[2], a2, b2)
                        heapq.heappush(heap, (-ub, used))
                        used += 1
    out = np.empty(3)
    cb, sb = math.cos(bt), math.sin(bt)
    out[0], out[1], out[2] = bu - (cb * gx - sb * gy), bv - (sb * gx + cb * gy), bt
    return out, best_n
