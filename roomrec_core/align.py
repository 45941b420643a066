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

from roomrec_core import kernels
from roomrec_core.fit import DerivedCache, ModelLookup, transform_batch
from roomrec_core.geometry import FloatArray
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
    # every pair i < j at least min_pair_distance_m apart votes for its (angle, rho) bucket
    n_ang = int(round(math.pi / angle_bin_rad))
    votes, sum_phi, sum_rho = kernels.pair_line_votes(
        x, y, float(min_pair_distance_m), n_ang, float(rho_bin_m)
    )
    n_top = min(4 * n_lines, len(votes))
    top = np.argpartition(-votes, n_top - 1)[:n_top]
    top = top[np.lexsort((top, -votes[top]))]  # most votes first, ties by bucket: order-free
    top = top[votes[top] > 0]

    # refit the best buckets' lines (total least squares on the band's points around each
    # bucket's mean line: a bucket's edge may run right along a wall)
    cnt, cen, fit_phi = kernels.band_line_fits(
        x, y, sum_phi[top] / votes[top], sum_rho[top] / votes[top], float(inlier_m)
    )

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
    poses, err = kernels.line_pair_alignments(
        model_lines.angle_rad,
        model_lines.anchor_xy,
        data_lines.angle_rad,
        data_lines.anchor_xy,
        float(min_pair_angle_rad),
        float(angle_tolerance_rad),
    )
    return poses, err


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
    peaks: FloatArray = kernels.rotation_peaks(
        model_lines.angle_rad,
        model_lines.votes,
        data_lines.angle_rad,
        data_lines.votes,
        int(n_rotations),
        float(bin_rad),
    )
    return peaks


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
    k = min(peaks_per_rotation, len(model_xy) * len(data_xy))
    poses: FloatArray = kernels.translation_votes(
        np.ascontiguousarray(model_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(model_xy[:, 1], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 0], dtype=np.float64),
        np.ascontiguousarray(data_xy[:, 1], dtype=np.float64),
        np.ascontiguousarray(rotations_rad, dtype=np.float64),
        float(bin_m),
        k,
    )
    return poses
