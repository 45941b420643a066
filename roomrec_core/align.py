"""Initial alignments: the memo's Hough line groups and line-pair alignments, plus a fallback.

The memo (section 4) finds colinear groups by Hough bucketing of the lines through all point
pairs, keeps the ten most frequent lines, pairs them at more than 20 degrees, and aligns model
and data line pairs whose angles agree within 10 degrees. A line's direction is only known up
to 180 degrees and a pair can be matched in either order, so each agreeing pair of pairs gives
the rotations ``theta`` and ``theta + pi`` for each consistent order.

Where a room has too few line pairs (a corridor is two parallel lines; clutter has none), the
"other grouping" of :func:`rotation_search_guesses` scores every rotation on a coarse step
and every translation at once by cross-correlating the data with the model's grid (FFT).

Poses are arrays ``(x, y, theta)`` of the data frame in the model frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roomrec_core.fit import DerivedCache, ModelLookup, transform_batch
from roomrec_core.geometry import FloatArray, wrap_angle
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.model import RoomModel


@dataclass(frozen=True, eq=False)
class Lines:
    """The most frequent lines of a point set.

    Attributes
    ----------
    angle_rad : ndarray, shape (L,)
        Line directions in [0, pi).
    anchor_xy : ndarray, shape (L, 2)
        A point on each line (the centroid of its points), metres.
    votes : ndarray, shape (L,)
        Point pairs that voted for the line's bucket.
    """

    angle_rad: FloatArray
    anchor_xy: FloatArray
    votes: FloatArray

    def __len__(self) -> int:
        return len(self.angle_rad)


def hough_lines(
    points_xy: FloatArray,
    *,
    n_lines: int = 10,
    angle_bin_rad: float = math.radians(3.0),
    rho_bin_m: float = CELL_SIZE_M,
    min_pair_distance_m: float = 0.5,
    inlier_m: float = 0.2,
    merge_angle_rad: float = math.radians(8.0),
    merge_m: float = 0.45,
) -> Lines:
    """The ``n_lines`` most frequent lines through pairs of points (Hough bucketing).

    Every pair of points at least ``min_pair_distance_m`` apart votes for the (angle, rho)
    bucket of the line through it. Buckets are taken by decreasing votes; each is refitted
    (total least squares) to the points within ``inlier_m`` of it, and dropped when it is a
    line already taken found again through a neighbouring bucket (direction within
    ``merge_angle_rad``, offset within ``merge_m``: a wall's cells scatter over buckets).
    """
    n = len(points_xy)
    if n < 2:
        return Lines(np.empty(0), np.empty((0, 2)), np.empty(0))
    x = np.ascontiguousarray(points_xy[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points_xy[:, 1], dtype=np.float64)
    # all pairs i < j (row-major, as np.triu_indices) at least min_pair_distance_m apart
    dxm = x[None, :] - x[:, None]
    dym = y[None, :] - y[:, None]
    far = dxm * dxm + dym * dym >= min_pair_distance_m**2
    far &= np.tri(n, n, 0, dtype=bool).T == 0
    i, j = np.nonzero(far)
    dx, dy = dxm[i, j], dym[i, j]
    phi = np.mod(np.arctan2(dy, dx), math.pi)
    # normal (-sin, cos) gives rho = -x sin(phi) + y cos(phi)
    rho = -x[i] * np.sin(phi) + y[i] * np.cos(phi)
    n_ang = int(round(math.pi / angle_bin_rad))
    a_bin = np.minimum((phi / (math.pi / n_ang)).astype(np.int64), n_ang - 1)
    r_bin = np.floor(rho / rho_bin_m).astype(np.int64)
    r_off = r_bin.min(initial=0)
    r_span = r_bin.max(initial=0) - r_off + 1
    key = a_bin * r_span + (r_bin - r_off)
    votes = np.bincount(key, minlength=n_ang * r_span)
    n_top = min(4 * n_lines, len(votes))
    top = np.argpartition(-votes, n_top - 1)[:n_top]
    top = top[np.lexsort((top, -votes[top]))]  # most votes first, ties by bucket: order-free
    top = top[votes[top] > 0]

    # refit the best buckets' lines at once (total least squares on the band's points
    # around each bucket's mean line: a bucket's edge may run right along a wall)
    phi0 = np.bincount(key, weights=phi, minlength=len(votes))[top] / votes[top]
    rho0 = np.bincount(key, weights=rho, minlength=len(votes))[top] / votes[top]
    band = (
        np.abs(
            -points_xy[None, :, 0] * np.sin(phi0)[:, None]
            + points_xy[None, :, 1] * np.cos(phi0)[:, None]
            - rho0[:, None]
        )
        < inlier_m
    ).astype(np.float64)
    cnt = band.sum(axis=1)
    cen = band @ points_xy / np.maximum(cnt, 1)[:, None]
    dx = points_xy[None, :, 0] - cen[:, 0:1]
    dy = points_xy[None, :, 1] - cen[:, 1:2]
    sxx = np.einsum("bn,bn,bn->b", band, dx, dx)
    syy = np.einsum("bn,bn,bn->b", band, dy, dy)
    sxy = np.einsum("bn,bn,bn->b", band, dx, dy)
    fit_phi = np.mod(0.5 * np.arctan2(2 * sxy, sxx - syy), math.pi)

    # same[k, q]: bucket k's line is bucket q's found again (same direction, same place)
    dphi = 2 * (fit_phi[:, None] - fit_phi[None, :])
    dang = np.abs((dphi + math.pi) % (2 * math.pi) - math.pi) / 2
    off = np.abs(
        -(cen[:, None, 0] - cen[None, :, 0]) * np.sin(fit_phi)[None, :]
        + (cen[:, None, 1] - cen[None, :, 1]) * np.cos(fit_phi)[None, :]
    )
    same = (dang < merge_angle_rad) & (off < merge_m)
    taken: list[int] = []
    for k in np.flatnonzero(cnt >= 2):
        if taken and same[k, taken].any():
            continue
        taken.append(int(k))
        if len(taken) == n_lines:
            break
    angles = fit_phi[taken]
    anchors = cen[taken]
    line_votes = votes[top[taken]].astype(np.float64)
    return Lines(angles, anchors.reshape(-1, 2), line_votes)


def _line_pairs(lines: Lines, min_angle_rad: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pairs (a, b) of lines with a < b at more than ``min_angle_rad``.

    Returns the pair indices (P, 2), the directed angle from a to b modulo pi (P,), and the
    intersection points (P, 2).
    """
    if len(lines) < 2:
        return np.empty((0, 2), dtype=np.int64), np.empty(0), np.empty((0, 2))
    a, b = np.triu_indices(len(lines), k=1)
    rel = np.mod(lines.angle_rad[b] - lines.angle_rad[a], math.pi)
    between = np.minimum(rel, math.pi - rel)
    keep = between > min_angle_rad
    a, b, rel = a[keep], b[keep], rel[keep]
    ua = np.column_stack((np.cos(lines.angle_rad[a]), np.sin(lines.angle_rad[a])))
    ub = np.column_stack((np.cos(lines.angle_rad[b]), np.sin(lines.angle_rad[b])))
    pa, pb = lines.anchor_xy[a], lines.anchor_xy[b]
    # pa + s ua = pb + t ub  ->  s = cross(pb - pa, ub) / cross(ua, ub)
    cross = ua[:, 0] * ub[:, 1] - ua[:, 1] * ub[:, 0]
    diff = pb - pa
    s = (diff[:, 0] * ub[:, 1] - diff[:, 1] * ub[:, 0]) / cross
    corner = pa + s[:, None] * ua
    return np.column_stack((a, b)), rel, corner


def line_pair_guesses(
    model_lines: Lines,
    data_lines: Lines,
    *,
    min_pair_angle_rad: float = math.radians(20.0),
    angle_tolerance_rad: float = math.radians(10.0),
) -> tuple[FloatArray, FloatArray]:
    """Alignments of data line pairs onto model line pairs with agreeing angles.

    Returns
    -------
    poses : ndarray, shape (G, 3)
        Candidate poses (data frame in model frame): the rotation takes the data lines'
        directions onto the model lines' (both 180-degree choices), the translation takes the
        data pair's intersection onto the model pair's.
    right_angle_error_rad : ndarray, shape (G,)
        How far each pair's angle is from 90 degrees (the memo ranks by it).
    """
    mp, m_rel, m_corner = _line_pairs(model_lines, min_pair_angle_rad)
    dp, d_rel, d_corner = _line_pairs(data_lines, min_pair_angle_rad)
    if len(mp) == 0 or len(dp) == 0:
        return np.empty((0, 3)), np.empty(0)
    # data pair (a, b) onto model pair in order (a', b') or swapped (b', a')
    out_poses, out_err = [], []
    for swapped in (False, True):
        m_dir = np.mod(math.pi - m_rel, math.pi) if swapped else m_rel
        m_first = mp[:, 1] if swapped else mp[:, 0]
        m_second = mp[:, 0] if swapped else mp[:, 1]
        diff = np.abs(d_rel[:, None] - m_dir[None, :])
        diff = np.minimum(diff, math.pi - diff)
        di, mi = np.nonzero(diff <= angle_tolerance_rad)
        if len(di) == 0:
            continue
        th1 = model_lines.angle_rad[m_first[mi]] - data_lines.angle_rad[dp[di, 0]]
        th2 = model_lines.angle_rad[m_second[mi]] - data_lines.angle_rad[dp[di, 1]]
        # average the two rotation estimates modulo pi
        delta = np.mod(th2 - th1 + math.pi / 2, math.pi) - math.pi / 2
        theta = th1 + delta / 2
        for flip in (0.0, math.pi):
            th = theta + flip
            c, s = np.cos(th), np.sin(th)
            dc = d_corner[di]
            t = m_corner[mi] - np.column_stack(
                (c * dc[:, 0] - s * dc[:, 1], s * dc[:, 0] + c * dc[:, 1])
            )
            out_poses.append(np.column_stack((t, np.mod(th + math.pi, 2 * math.pi) - math.pi)))
            pair_angle = np.minimum(d_rel[di], math.pi - d_rel[di])
            out_err.append(np.abs(pair_angle - math.pi / 2))
    if not out_poses:
        return np.empty((0, 3)), np.empty(0)
    return np.concatenate(out_poses), np.concatenate(out_err)


def rotation_search_guesses(
    lookup: ModelLookup,
    data_xy: FloatArray,
    *,
    rotation_step_rad: float = math.radians(5.0),
    radius_m: float = 0.3,
    peaks_per_rotation: int = 1,
) -> tuple[FloatArray, FloatArray]:
    """Coarse search over all rotations and translations by grid cross-correlation.

    For each rotation on a ``rotation_step_rad`` step, the rotated data are rasterized on the
    model lookup's grid and cross-correlated (FFT) with the model's "within ``radius_m``"
    mask; the best translations of each rotation are the guesses.

    Returns
    -------
    poses : ndarray, shape (G, 3)
    scores : ndarray, shape (G,)
        Data points landing within ``radius_m`` of the model (at the grid's resolution).
    """
    from numpy.fft import irfft2, rfft2

    cell = lookup.cell_m
    near = lookup.nearest >= 0
    # mask of cells whose centre is within radius of the model: from the exact distances
    h, w = near.shape
    ys = lookup.origin_xy[1] + (np.arange(h) + 0.5) * cell
    xs = lookup.origin_xy[0] + (np.arange(w) + 0.5) * cell
    gx, gy = np.meshgrid(xs, ys)
    nearest_pts = lookup.points_xy[np.maximum(lookup.nearest, 0)]
    mask = near & (np.hypot(nearest_pts[..., 0] - gx, nearest_pts[..., 1] - gy) < radius_m)

    thetas = np.arange(0.0, 2 * math.pi, rotation_step_rad)
    rot = transform_batch(np.column_stack((np.zeros_like(thetas),) * 2 + (thetas,)), data_xy)
    lo = rot.min(axis=(0, 1))
    hi = rot.max(axis=(0, 1))
    dh, dw = (np.ceil((hi - lo) / cell).astype(int) + 1)[::-1]
    fh, fw = h + dh, w + dw
    raster = np.zeros((len(thetas), dh, dw))
    ij = np.floor((rot - lo) / cell).astype(np.int64)
    k = np.repeat(np.arange(len(thetas)), len(data_xy))
    np.add.at(raster, (k, ij[..., 1].ravel(), ij[..., 0].ravel()), 1.0)
    # correlation c[u, v] = sum_ij mask[i + u, j + v] raster[i, j]: convolve with the flip
    spec = rfft2(mask.astype(np.float64), s=(fh, fw))[None] * rfft2(
        raster[:, ::-1, ::-1], s=(fh, fw)
    )
    corr = irfft2(spec, s=(fh, fw))
    flat = corr.reshape(len(thetas), -1)
    top = np.argsort(-flat, axis=1)[:, :peaks_per_rotation]
    scores = np.take_along_axis(flat, top, axis=1).ravel()
    r_idx, c_idx = np.divmod(top.ravel(), fw)
    # full-convolution index (r, c) puts raster cell (0, 0) at mask cell (r - dh + 1, c - dw + 1)
    shift_x = lookup.origin_xy[0] + (c_idx - dw + 1) * cell - lo[0]
    shift_y = lookup.origin_xy[1] + (r_idx - dh + 1) * cell - lo[1]
    th = np.repeat(thetas, peaks_per_rotation)
    poses = np.column_stack((shift_x, shift_y, np.mod(th + math.pi, 2 * math.pi) - math.pi))
    return poses, np.round(scores)


_MODEL_LINES: DerivedCache[Lines] = DerivedCache()


def model_lines(model: RoomModel) -> Lines:
    """The (cached) default :func:`hough_lines` of a model, dropped with the model.

    An equal model (same points and weights) seen recently shares the lines already found.
    """
    return _MODEL_LINES.get(model, lambda m: hough_lines(np.asarray(m.points_xy)))


def rotation_candidates(
    model_lines: Lines,
    data_lines: Lines,
    *,
    n_rotations: int = 3,
    bin_rad: float = math.radians(2.0),
) -> FloatArray:
    """Rotations (mod pi) that bring many data line directions onto model line directions.

    Every model/data line pair votes for ``angle_model - angle_data`` (mod pi), weighted by
    the product of the two lines' votes; the ``n_rotations`` highest peaks of the (circularly
    smoothed) histogram are returned, each refined to the weighted mean of its votes.
    """
    if len(model_lines) == 0 or len(data_lines) == 0:
        return np.empty(0)
    diff = np.mod(model_lines.angle_rad[:, None] - data_lines.angle_rad[None, :], math.pi)
    w = np.sqrt(model_lines.votes[:, None] * data_lines.votes[None, :])
    n_bins = int(round(math.pi / bin_rad))
    b = np.minimum((diff / (math.pi / n_bins)).astype(np.int64), n_bins - 1).ravel()
    hist = np.bincount(b, weights=w.ravel(), minlength=n_bins)
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    out: list[float] = []
    for k in np.argsort(-smooth, kind="stable"):
        if smooth[k] <= 0 or len(out) == n_rotations:
            break
        centre = (k + 0.5) * math.pi / n_bins
        if any(abs(wrap_angle(2 * (centre - o))) / 2 < 3 * bin_rad for o in out):
            continue
        near = np.abs(np.mod(diff.ravel() - centre + math.pi / 2, math.pi) - math.pi / 2)
        sel = near < 1.5 * bin_rad
        off = np.mod(diff.ravel()[sel] - centre + math.pi / 2, math.pi) - math.pi / 2
        out.append(centre + float(np.average(off, weights=w.ravel()[sel])))
    return np.array(out)


def translation_vote_guesses(
    model_xy: FloatArray,
    data_xy: FloatArray,
    rotations_rad: FloatArray,
    *,
    bin_m: float = 0.4,
    peaks_per_rotation: int = 2,
    max_model_points: int = 64,
) -> FloatArray:
    """For each rotation, the translations most model/data point pairs agree on.

    Every (model point, rotated data point) pair votes for the translation between them on a
    ``bin_m`` grid (a sparse cross-correlation of the two point sets); the best bins of each
    rotation, refined to the mean vote of their 3x3 neighbourhood, give the guesses, (G, 3).
    At most about ``max_model_points`` (evenly strided) model points vote.
    """
    n_rot = len(rotations_rad)
    if n_rot == 0 or len(model_xy) == 0 or len(data_xy) == 0:
        return np.empty((0, 3))
    model_xy = model_xy[:: max(1, len(model_xy) // max_model_points)]
    c, s = np.cos(rotations_rad), np.sin(rotations_rad)
    rdx = c[:, None] * data_xy[None, :, 0] - s[:, None] * data_xy[None, :, 1]
    rdy = s[:, None] * data_xy[None, :, 0] + c[:, None] * data_xy[None, :, 1]
    tx = (model_xy[None, :, None, 0] - rdx[:, None, :]).reshape(n_rot, -1)
    ty = (model_xy[None, :, None, 1] - rdy[:, None, :]).reshape(n_rot, -1)
    ix = np.floor(tx * (1.0 / bin_m)).astype(np.int64)
    iy = np.floor(ty * (1.0 / bin_m)).astype(np.int64)
    x0, y0 = ix.min() - 1, iy.min() - 1
    w = int(ix.max() - x0) + 2
    h = int(iy.max() - y0) + 2
    ix -= x0
    iy -= y0
    key = (np.arange(n_rot)[:, None] * h + iy) * w + ix
    flat = np.bincount(key.ravel(), minlength=n_rot * h * w).reshape(n_rot, -1)
    k = min(peaks_per_rotation, flat.shape[1])
    top = np.argpartition(-flat, k - 1, axis=1)[:, :k]
    row, col = np.divmod(top, w)  # (n_rot, k)
    # mean translation of the votes in the 3x3 window around each peak (|d| <= 1 as
    # 0 <= d + 1 <= 2, unsigned)
    near_y = (iy[:, None, :] - (row - 1)[:, :, None]).astype(np.uint64) <= 2
    near_x = (ix[:, None, :] - (col - 1)[:, :, None]).astype(np.uint64) <= 2
    sel = near_y & near_x
    weight = sel.astype(np.float64)
    n_sel = weight.sum(axis=2)
    out = np.empty((n_rot, k, 3))
    out[..., 0] = np.einsum("rkv,rv->rk", weight, tx) / n_sel
    out[..., 1] = np.einsum("rkv,rv->rk", weight, ty) / n_sel
    out[..., 2] = (np.asarray(rotations_rad)[:, None] + math.pi) % (2 * math.pi) - math.pi
    return out.reshape(-1, 3)
