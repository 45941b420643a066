"""From 3-D line segments to groundplane feature points, with the memo's filter.

The memo keeps only long vertical stereo segments (at least 2 ft tall, slope of at
least 4, i.e. within about 14 degrees of vertical), drops floor and ceiling
features, and projects what is left onto the groundplane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from roomrec_core.geometry import FloatArray


@dataclass(frozen=True)
class SegmentFilter:
    """Limits of the memo's segment filter (defaults are the memo's values).

    Attributes
    ----------
    min_length_m : float
        Shortest segment kept (2 ft).
    min_slope : float
        Smallest ``|dz| / horizontal length`` kept.
    floor_max_z_m : float
        A segment lying wholly below this height is a floor feature.
    ceiling_min_z_m : float
        A segment lying wholly above this height is a ceiling feature.
    """

    min_length_m: float = 0.61
    min_slope: float = 4.0
    floor_max_z_m: float = 0.05
    ceiling_min_z_m: float = 2.5


def as_segments(segments: ArrayLike) -> FloatArray:
    """Validate segments as a float64 array of shape (N, 6): x1, y1, z1, x2, y2, z2."""
    arr = np.asarray(segments, dtype=np.float64)
    if arr.size == 0:
        return np.empty((0, 6), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ValueError(
            f"segments must have shape (N, 6) as [[x1, y1, z1, x2, y2, z2], ...], got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("segments hold NaN or infinite values; drop those segments")
    return arr


def keep_mask(segments: ArrayLike, limits: SegmentFilter = SegmentFilter()) -> np.ndarray:
    """Boolean mask of shape (N,): which segments pass the memo's filter."""
    seg = as_segments(segments)
    d = seg[:, 3:] - seg[:, :3]
    length = np.linalg.norm(d, axis=1)
    horizontal = np.hypot(d[:, 0], d[:, 1])
    dz = np.abs(d[:, 2])
    steep = dz >= limits.min_slope * horizontal
    z_lo = np.minimum(seg[:, 2], seg[:, 5])
    z_hi = np.maximum(seg[:, 2], seg[:, 5])
    floor = z_hi <= limits.floor_max_z_m
    ceiling = z_lo >= limits.ceiling_min_z_m
    return (length >= limits.min_length_m) & steep & ~floor & ~ceiling


def project_segments(segments: ArrayLike, limits: SegmentFilter = SegmentFilter()) -> FloatArray:
    """Filter segments and project the kept ones to groundplane points.

    Parameters
    ----------
    segments : array_like, shape (N, 6)
        3-D segments in the scan frame, metres.
    limits : SegmentFilter
        The filter's limits.

    Returns
    -------
    ndarray, shape (M, 2)
        The midpoint of each kept segment, projected onto the floor (x, y).
    """
    seg = as_segments(segments)
    kept = seg[keep_mask(seg, limits)]
    return 0.5 * (kept[:, 0:2] + kept[:, 3:5])
