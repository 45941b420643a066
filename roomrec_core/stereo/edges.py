"""Near-vertical intensity edges of one image, with sub-pixel column, orientation and sign."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from roomrec_core.geometry import FloatArray
from roomrec_core.stereo.config import DEFAULT_CONFIG, StereoConfig

IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class Edges:
    """Edge pixels of one image, sorted by row then column.

    Attributes
    ----------
    row : ndarray of int, shape (N,)
        Image row (pixels).
    col : ndarray of int, shape (N,)
        Column of the pixel where the gradient peaks along the row.
    x : ndarray of float, shape (N,)
        Sub-pixel edge column (parabola through the gradient at ``col - 1, col, col + 1``).
    gx, gy : ndarray of float, shape (N,)
        Intensity gradient (grey levels per pixel) of the smoothed image; ``sign(gx)``
        is the contrast sign (dark to bright going right is positive).
    angle_rad : ndarray of float, shape (N,)
        Gradient direction ``atan2(gy, gx)`` folded into (-pi/2, pi/2].
    level_left, level_right : ndarray of float, shape (N,)
        Grey levels of the smoothed image a few pixels left and right of the edge.
    """

    row: IntArray
    col: IntArray
    x: FloatArray
    gx: FloatArray
    gy: FloatArray
    angle_rad: FloatArray
    level_left: FloatArray
    level_right: FloatArray

    def __len__(self) -> int:
        return len(self.row)


def _sample_row(img: NDArray[np.floating], row: IntArray, x: FloatArray) -> FloatArray:
    """Linear interpolation of ``img`` along rows at float columns ``x``."""
    w = img.shape[1]
    x = np.clip(x, 0.0, w - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 2)
    t = x - x0
    return (1.0 - t) * img[row, x0] + t * img[row, x0 + 1]


def detect_edges(image: NDArray[np.uint8], *, config: StereoConfig = DEFAULT_CONFIG) -> Edges:
    """Find the near-vertical edges of a grayscale image.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W)
        A rectified grayscale image.
    config : StereoConfig
        Smoothing, Canny thresholds and the largest edge tilt from the image vertical.

    Returns
    -------
    Edges
        Canny edge pixels whose gradient is within ``max_edge_tilt_deg`` of horizontal and
        peaks along their row, sorted by (row, column); none within ``2 smooth_sigma_px + 1``
        columns of the left and right borders.
    """
    smooth_f = np.asarray(
        cv2.GaussianBlur(image.astype(np.float32), (0, 0), config.smooth_sigma_px), dtype=np.float32
    )
    smooth = np.clip(smooth_f + 0.5, 0, 255).astype(np.uint8)
    canny = cv2.Canny(smooth, config.canny_low, config.canny_high, L2gradient=True)
    # Canny (on the 8-bit image) may mark the pixel next to the float gradient's peak.
    mask = cv2.dilate(canny, np.ones((1, 3), np.uint8)) > 0
    gx = cv2.Sobel(smooth_f, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(smooth_f, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    mag = np.abs(gx)
    peak = np.zeros_like(mask)
    peak[:, 1:-1] = (mag[:, 1:-1] >= mag[:, :-2]) & (mag[:, 1:-1] > mag[:, 2:])
    # Near the left and right borders the smoothing sees a mirrored image: no edges there.
    margin = int(math.ceil(2.0 * config.smooth_sigma_px)) + 1
    peak[:, :margin] = False
    peak[:, -margin:] = False
    steep = np.abs(gy) <= math.tan(math.radians(config.max_edge_tilt_deg)) * mag
    row, col = np.nonzero(mask & peak & steep)
    row = row.astype(np.int64)
    col = col.astype(np.int64)
    a, b, c = mag[row, col - 1], mag[row, col], mag[row, col + 1]
    den = a - 2.0 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
    x = col + np.clip(offset, -0.5, 0.5)
    egx = gx[row, col].astype(np.float64)
    egy = gy[row, col].astype(np.float64)
    angle = np.arctan2(egy, egx)
    angle = np.where(angle > math.pi / 2, angle - math.pi, angle)
    angle = np.where(angle <= -math.pi / 2, angle + math.pi, angle)
    off = config.side_offset_px
    return Edges(
        row=row,
        col=col,
        x=x.astype(np.float64),
        gx=egx,
        gy=egy,
        angle_rad=angle,
        level_left=_sample_row(smooth_f, row, x - off).astype(np.float64),
        level_right=_sample_row(smooth_f, row, x + off).astype(np.float64),
    )
