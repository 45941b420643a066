"""Matched edge pixels -> chains -> straight 3-D segments in the robot frame."""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from roomrec_core.geometry import FloatArray
from roomrec_core.stereo.camera import Camera
from roomrec_core.stereo.config import DEFAULT_CONFIG, StereoConfig
from roomrec_core.stereo.edges import Edges, IntArray
from roomrec_core.stereo.matching import EdgeMatches


def link_chains(
    matches: EdgeMatches, left: Edges, *, width: int, config: StereoConfig = DEFAULT_CONFIG
) -> IntArray:
    """Label matched edge pixels with their chain (connected along columns).

    A pixel links to the matched pixel in the nearest following row (at most
    ``max_link_gap_rows`` below) at column ``col - 1 .. col + 1`` with the same contrast
    sign whose disparity differs least (at most ``max_link_step_px``); chains are the
    connected components of these links.

    Returns
    -------
    ndarray of int, shape (M,)
        Chain label of each match.
    """
    m = len(matches)
    if m == 0:
        return np.empty(0, dtype=np.int64)
    col = left.col[matches.left_index]
    sign = np.sign(left.gx[matches.left_index])
    stride = width + 2
    keys = matches.row * stride + col
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    best = np.full(m, -1, dtype=np.int64)
    for gap in range(1, config.max_link_gap_rows + 1):
        step_this = np.full(m, np.inf)
        best_this = np.full(m, -1, dtype=np.int64)
        for dc in (-1, 0, 1):
            target = (matches.row + gap) * stride + col + dc
            pos = np.minimum(np.searchsorted(sorted_keys, target), m - 1)
            found = sorted_keys[pos] == target
            j = order[pos]
            step = np.abs(matches.disparity_px[j] - matches.disparity_px)
            better = (
                found & (sign[j] == sign) & (step <= config.max_link_step_px) & (step < step_this)
            )
            best_this = np.where(better, j, best_this)
            step_this = np.where(better, step, step_this)
        # Nearest row first: a link across a gap only where no closer one exists.
        best = np.where(best < 0, best_this, best)
    src = np.nonzero(best >= 0)[0]
    graph = coo_matrix((np.ones(len(src)), (src, best[src])), shape=(m, m))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def _fit(v: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least-squares lines ``y[:, c] = p0 + p1 * v``; returns coefficients (2, C) and residuals."""
    a = np.stack([np.ones_like(v), v], axis=1)
    coef = np.linalg.lstsq(a, y, rcond=None)[0].astype(np.float64)
    return coef, (y - a @ coef).astype(np.float64)


def _split_fit(
    v: FloatArray, y: FloatArray, config: StereoConfig
) -> list[tuple[float, float, FloatArray]]:
    """Split-and-merge line fit of a chain sorted by row ``v``; ``y`` = (column, disparity).

    Returns ``(v_start, v_end, coef)`` for each straight piece of at least ``min_chain_px``
    rows.
    """
    pieces: list[tuple[float, float, FloatArray]] = []
    stack = [(0, len(v))]
    while stack:
        lo, hi = stack.pop()
        if v[hi - 1] - v[lo] + 1 < config.min_chain_px:
            continue
        coef, res = _fit(v[lo:hi], y[lo:hi])
        worst = int(np.argmax(np.max(np.abs(res), axis=1)))
        if np.abs(res[worst]).max() <= config.max_line_residual_px:
            pieces.append((float(v[lo]), float(v[hi - 1]), coef))
            continue
        cut = lo + worst
        # Split at the worst point; it goes with neither half if at an end.
        if cut == lo:
            stack.append((lo + 1, hi))
        elif cut == hi - 1:
            stack.append((lo, hi - 1))
        else:
            stack += [(lo, cut), (cut + 1, hi)]
    # Merge step: consecutive pieces that fit one line together.
    pieces.sort(key=lambda p: p[0])
    merged: list[tuple[float, float, FloatArray]] = []
    for piece in pieces:
        if merged:
            sel = (v >= merged[-1][0]) & (v <= piece[1])
            coef, res = _fit(v[sel], y[sel])
            if np.abs(res).max() <= config.max_line_residual_px:
                merged[-1] = (merged[-1][0], piece[1], coef)
                continue
        merged.append(piece)
    return merged


def _merge_collinear(
    vv: FloatArray, coef: FloatArray, config: StereoConfig
) -> tuple[FloatArray, FloatArray]:
    """Join pieces of one edge broken where its contrast changed (e.g. the background did).

    Pieces ``(S, 2)`` row ranges with line coefficients ``(S, 2, 2)`` are joined when
    one ends at most ``max_merge_gap_rows`` above where the other starts and each line,
    extended across the gap, meets the other within ``max_line_residual_px`` in column
    and disparity.
    """
    n = len(vv)
    if n < 2:
        return vv, coef

    def at(c: FloatArray, v: FloatArray) -> FloatArray:  # (..., 2) column, disparity
        return c[..., 0, :] + c[..., 1, :] * v[..., None]

    top, bottom = vv[:, 0], vv[:, 1]
    gap = top[None, :] - bottom[:, None]  # i above j
    tol = config.max_line_residual_px
    a_at_b = at(coef[:, None], np.broadcast_to(top[None, :], (n, n)))
    b_at_b = at(coef[None, :], np.broadcast_to(top[None, :], (n, n)))
    a_at_a = at(coef[:, None], np.broadcast_to(bottom[:, None], (n, n)))
    b_at_a = at(coef[None, :], np.broadcast_to(bottom[:, None], (n, n)))
    join = (
        (gap > 0)
        & (gap <= config.max_merge_gap_rows)
        & np.all(np.abs(a_at_b - b_at_b) <= tol, axis=2)
        & np.all(np.abs(a_at_a - b_at_a) <= tol, axis=2)
    )
    if not join.any():
        return vv, coef
    _, labels = connected_components(coo_matrix(join.astype(np.float64)), directed=False)
    out_v, out_c = [], []
    for lab in np.unique(labels):
        idx = np.flatnonzero(labels == lab)
        if len(idx) == 1:
            out_v.append(vv[idx[0]])
            out_c.append(coef[idx[0]])
            continue
        # Refit through points sampled along each piece, weighted by its length.
        v = np.concatenate([np.linspace(vv[i, 0], vv[i, 1], 5) for i in idx])
        y = np.concatenate([at(coef[i], np.linspace(vv[i, 0], vv[i, 1], 5)) for i in idx])
        c, res = _fit(v, y)
        if np.abs(res).max() <= tol:
            out_v.append(np.array([vv[idx, 0].min(), vv[idx, 1].max()]))
            out_c.append(c)
        else:
            out_v += [vv[i] for i in idx]
            out_c += [coef[i] for i in idx]
    return np.array(out_v), np.stack(out_c)


def triangulate(
    u: FloatArray, v: FloatArray, disparity_px: FloatArray, camera: Camera
) -> FloatArray:
    """Robot-frame points (N, 3) of left-image pixels ``(u, v)`` with their disparities.

    Camera frame z forward, x right, y down -> robot frame x forward, y left, z up, the
    left camera's optical centre at ``camera.height_m`` above the robot's origin.
    """
    z_cam = camera.fx * camera.baseline_m / disparity_px
    x_cam = (u - camera.cx) * z_cam / camera.fx
    y_cam = (v - camera.cy) * z_cam / camera.fy
    return np.stack([z_cam, -x_cam, camera.height_m - y_cam], axis=1)


def fit_segments(
    matches: EdgeMatches,
    labels: IntArray,
    camera: Camera,
    *,
    config: StereoConfig = DEFAULT_CONFIG,
) -> FloatArray:
    """Fit straight segments to each chain and triangulate their end points.

    Lines are fitted in (column, row, disparity) space, column and disparity as
    functions of the row: that space is a projective image of 3-D space
    (``(u, v, d) = (fx x + cx z, fy y + cy z, fx b) / z`` in camera coordinates), so its
    straight lines are exactly the straight 3-D lines, and the matching error there is
    about the same at every depth. The end points are then triangulated. Segments
    outside the depth range, or whose depth error
    ``z**2 * disparity_sigma_px / (fx * baseline_m)`` exceeds ``max_depth_sigma_m``,
    are dropped.

    Returns
    -------
    ndarray, shape (N, 6)
        ``x1, y1, z1, x2, y2, z2`` in the robot (view) frame, metres.
    """
    if len(matches) == 0:
        return np.empty((0, 6))
    seg_v, seg_coef = _chain_fits(matches, labels, config)
    if not seg_v:
        return np.empty((0, 6))
    vv, coef = _merge_collinear(np.array(seg_v), np.stack(seg_coef), config)
    return _end_points(vv, coef, camera, config)


def _chain_fits(
    matches: EdgeMatches, labels: IntArray, config: StereoConfig
) -> tuple[list[tuple[float, float]], list[FloatArray]]:
    """Straight pieces of every chain spanning at least ``config.min_chain_px`` rows.

    Returns
    -------
    list of (float, float), list of ndarray
        Each piece's first and last row, and its (2, 2) coefficients: column and
        disparity as ``coef[0] + coef[1] * row``.
    """
    order = np.lexsort((matches.row, labels))
    lab = labels[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    ends = np.r_[starts[1:], len(lab)]
    v_all = matches.row[order].astype(np.float64)
    y_all = np.stack([matches.x_left[order], matches.disparity_px[order]], axis=1)
    rows_span = v_all[ends - 1] - v_all[starts] + 1
    seg_v: list[tuple[float, float]] = []
    seg_coef: list[FloatArray] = []
    for s, e in zip(
        starts[rows_span >= config.min_chain_px],
        ends[rows_span >= config.min_chain_px],
        strict=True,
    ):
        for v0, v1, coef in _split_fit(v_all[s:e], y_all[s:e], config):
            seg_v.append((v0, v1))
            seg_coef.append(coef)
    return seg_v, seg_coef


def _end_points(
    vv: FloatArray, coef: FloatArray, camera: Camera, config: StereoConfig
) -> FloatArray:
    """Triangulated end points (N, 6) of the pieces inside the depth range and error bound.

    ``vv`` (M, 2) holds each piece's end rows, ``coef`` (M, 2, 2) its line coefficients.
    """
    u = coef[:, 0, None, 0] + coef[:, 1, None, 0] * vv
    d = coef[:, 0, None, 1] + coef[:, 1, None, 1] * vv
    fb = camera.fx * camera.baseline_m
    d_mid = d.mean(axis=1)
    with np.errstate(divide="ignore"):
        z_ends = fb / d
        z_mid = fb / d_mid
    sigma = z_mid**2 * config.disparity_sigma_px / fb
    ok = (
        np.all(d > 0, axis=1)
        & np.all((z_ends >= config.min_depth_m) & (z_ends <= config.max_depth_m), axis=1)
        & (sigma <= config.max_depth_sigma_m)
    )
    p1 = triangulate(u[ok, 0], vv[ok, 0], d[ok, 0], camera)
    p2 = triangulate(u[ok, 1], vv[ok, 1], d[ok, 1], camera)
    return np.concatenate([p1, p2], axis=1)


def rotate_segments(segments: FloatArray, heading_rad: float) -> FloatArray:
    """Rotate segments (N, 6) by ``heading_rad`` about the vertical axis (view -> scan frame)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    out = segments.copy()
    for i in (0, 3):
        out[:, i] = c * segments[:, i] - s * segments[:, i + 1]
        out[:, i + 1] = s * segments[:, i] + c * segments[:, i + 1]
    return out
