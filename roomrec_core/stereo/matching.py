"""Edge matching along epipolar rows: orientation, contrast sign, uniqueness, left-right check."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roomrec_core.geometry import FloatArray
from roomrec_core.stereo.config import DEFAULT_CONFIG, StereoConfig
from roomrec_core.stereo.edges import Edges, IntArray


@dataclass(frozen=True, eq=False)
class EdgeMatches:
    """Left edges matched to right edges of the same row.

    Attributes
    ----------
    row : ndarray of int, shape (M,)
        Image row.
    x_left, x_right : ndarray of float, shape (M,)
        Sub-pixel edge columns in the left and right image.
    disparity_px : ndarray of float, shape (M,)
        ``x_left - x_right`` (positive for points in front of the rig).
    left_index, right_index : ndarray of int, shape (M,)
        Indices into the left and right :class:`Edges`.
    cost : ndarray of float, shape (M,)
        Matching cost (0 is a perfect match).
    """

    row: IntArray
    x_left: FloatArray
    x_right: FloatArray
    disparity_px: FloatArray
    left_index: IntArray
    right_index: IntArray
    cost: FloatArray

    def __len__(self) -> int:
        return len(self.row)


def _pair_cost(a: Edges, ia: IntArray, b: Edges, ib: IntArray, config: StereoConfig) -> FloatArray:
    """Cost of matching edges ``a[ia]`` with ``b[ib]`` (same shapes); ``inf`` if incompatible."""
    max_angle = math.radians(config.max_orientation_diff_deg)
    d_angle = np.abs(a.angle_rad[ia] - b.angle_rad[ib])
    with np.errstate(divide="ignore", invalid="ignore"):
        log_ratio = np.abs(np.log(np.abs(a.gx[ia]) / np.abs(b.gx[ib])))
    d_left = np.abs(a.level_left[ia] - b.level_left[ib])
    d_right = np.abs(a.level_right[ia] - b.level_right[ib])
    cost = (
        d_angle / max_angle
        + log_ratio / math.log(config.max_gradient_ratio)
        + (np.minimum(d_left, d_right) + 0.25 * np.maximum(d_left, d_right)) / config.level_scale
    )
    ok = (
        (np.sign(a.gx[ia]) == np.sign(b.gx[ib]))
        & (d_angle <= max_angle)
        & (log_ratio <= math.log(config.max_gradient_ratio))
    )
    return np.where(ok, cost, np.inf)


def _best_partner(
    a: Edges, b: Edges, lo_px: float, hi_px: float, width: int, config: StereoConfig
) -> tuple[IntArray, FloatArray, FloatArray]:
    """For each edge of ``a``: best edge of ``b`` with ``x_b - x_a`` in [lo_px, hi_px].

    Returns the partner index (-1 if none), its cost and the second-best cost.
    """
    n = len(a)
    if n == 0 or len(b) == 0:
        return np.full(n, -1, dtype=np.int64), np.full(n, np.inf), np.full(n, np.inf)
    stride = float(width + 2)
    keys_b = b.row * stride + b.x
    order = np.argsort(keys_b, kind="stable")
    keys_b = keys_b[order]
    base = a.row * stride
    lo = np.searchsorted(keys_b, base + np.maximum(a.x + lo_px, -1.0), side="left")
    hi = np.searchsorted(keys_b, base + np.minimum(a.x + hi_px, width + 0.5), side="right")
    k = int(min(max(int(np.max(hi - lo)), 1), config.max_candidates))
    cand = lo[:, None] + np.arange(k)[None, :]
    valid = cand < hi[:, None]
    cand_b = order[np.minimum(cand, len(order) - 1)]
    ia = np.broadcast_to(np.arange(n)[:, None], cand.shape)
    cost = _pair_cost(a, ia.ravel(), b, cand_b.ravel(), config).reshape(cand.shape)
    cost = np.where(valid, cost, np.inf)
    best = np.argmin(cost, axis=1)
    rows = np.arange(n)
    best_cost = cost[rows, best]
    if k > 1:
        second = np.partition(cost, 1, axis=1)[:, 1]
    else:
        second = np.full(n, np.inf)
    partner = np.where(np.isfinite(best_cost), cand_b[rows, best], -1)
    return partner.astype(np.int64), best_cost, second


def match_edges(
    left: Edges,
    right: Edges,
    *,
    width: int,
    min_disparity_px: float,
    max_disparity_px: float,
    config: StereoConfig = DEFAULT_CONFIG,
) -> EdgeMatches:
    """Match left edges to right edges of the same row within a disparity range.

    Parameters
    ----------
    left, right : Edges
        Edges of the left and right image of a rectified pair (see ``detect_edges``).
    width : int
        Image width in pixels.
    min_disparity_px, max_disparity_px : float
        Disparity range searched; ``x_right = x_left - disparity``.
    config : StereoConfig
        Orientation, gradient-strength and grey-level tolerances, uniqueness ratio.

    Returns
    -------
    EdgeMatches
        Matches that are compatible (same contrast sign, similar orientation and
        strength), unique (cost below ``uniqueness_ratio`` of the runner-up) and
        left-right consistent (the right edge's best left partner is the same edge).
    """
    if not 0.0 <= min_disparity_px < max_disparity_px:
        raise ValueError(
            f"need 0 <= min_disparity_px < max_disparity_px, got {min_disparity_px}, "
            f"{max_disparity_px}"
        )
    # Left to right: x_right - x_left in [-max, -min].
    r_of_l, cost_l, second_l = _best_partner(
        left, right, -max_disparity_px, -min_disparity_px, width, config
    )
    # Right to left: x_left - x_right in [min, max].
    l_of_r, _, _ = _best_partner(right, left, min_disparity_px, max_disparity_px, width, config)
    has = r_of_l >= 0
    unique = cost_l < config.uniqueness_ratio * second_l
    consistent = np.zeros(len(left), dtype=bool)
    consistent[has] = l_of_r[r_of_l[has]] == np.nonzero(has)[0]
    il = np.nonzero(has & unique & consistent)[0]
    ir = r_of_l[il]
    xl, xr = left.x[il], right.x[ir]
    return EdgeMatches(
        row=left.row[il],
        x_left=xl,
        x_right=xr,
        disparity_px=xl - xr,
        left_index=il.astype(np.int64),
        right_index=ir.astype(np.int64),
        cost=cost_l[il],
    )
