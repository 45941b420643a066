"""Stereo scans: rectified image pairs -> edge features -> long vertical 3-D segments."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from roomrec_core.geometry import FloatArray


@dataclass(frozen=True)
class Camera:
    """A rectified stereo rig; the left camera is the reference, optical axis horizontal."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    height_m: float


@dataclass(frozen=True, eq=False)
class StereoView:
    """One rectified pair taken at ``heading_rad`` (counter-clockwise from view 0)."""

    heading_rad: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]


def extract_segments(views: Sequence[StereoView], camera: Camera) -> FloatArray:
    """3-D segments (N, 6) ``x1, y1, z1, x2, y2, z2`` in the scan frame (view 0's)."""
    raise NotImplementedError


__all__ = ["Camera", "StereoView", "extract_segments"]
