"""SE(2) poses and frame helpers.

Frames follow REP-103 (x forward, y left, z up). A ``Pose2`` named ``a_from_b``
maps points expressed in frame ``b`` into frame ``a``:
``p_a = R(theta) @ p_b + [x, y]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(theta_rad: float) -> float:
    """Return ``theta_rad`` wrapped into [-pi, pi)."""
    return (theta_rad + math.pi) % (2.0 * math.pi) - math.pi


def as_points(points_xy: ArrayLike, *, name: str = "points_xy") -> FloatArray:
    """Validate and return ``points_xy`` as a float64 array of shape (N, 2).

    Raises
    ------
    ValueError
        If the input is not (N, 2) or holds NaN or infinite values.
    """
    arr = np.asarray(points_xy, dtype=np.float64)
    if arr.size == 0:
        return np.empty((0, 2), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {arr.shape}; pass [[x, y], ...]")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} holds NaN or infinite values; drop those points")
    return arr


@dataclass(frozen=True)
class Pose2:
    """A rigid transform in the plane: ``p_out = R(theta) @ p_in + [x, y]``.

    Attributes
    ----------
    x, y : float
        Translation in metres.
    theta : float
        Rotation in radians, counter-clockwise.
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    @staticmethod
    def identity() -> Pose2:
        return Pose2(0.0, 0.0, 0.0)

    @staticmethod
    def from_matrix(matrix: ArrayLike) -> Pose2:
        """Build from a 3x3 homogeneous matrix (or a 2x3 affine matrix)."""
        m = np.asarray(matrix, dtype=np.float64)
        return Pose2(float(m[0, 2]), float(m[1, 2]), math.atan2(m[1, 0], m[0, 0]))

    def rotation(self) -> FloatArray:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s], [s, c]], dtype=np.float64)

    def as_matrix(self) -> FloatArray:
        """The 3x3 homogeneous matrix."""
        m = np.eye(3, dtype=np.float64)
        m[:2, :2] = self.rotation()
        m[:2, 2] = (self.x, self.y)
        return m

    def apply(self, points_xy: ArrayLike) -> FloatArray:
        """Map points of shape (N, 2) from the input frame to the output frame."""
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        return pts @ self.rotation().T + np.array([self.x, self.y])

    def compose(self, other: Pose2) -> Pose2:
        """``self @ other``: first ``other``, then ``self`` (``a_from_b @ b_from_c``)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
        )

    def __matmul__(self, other: Pose2) -> Pose2:
        return self.compose(other)

    def inverse(self) -> Pose2:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2(
            -(c * self.x + s * self.y), -(-s * self.x + c * self.y), wrap_angle(-self.theta)
        )

    def distance_to(self, other: Pose2) -> tuple[float, float]:
        """Translation distance (m) and absolute rotation difference (rad) to ``other``."""
        return (
            math.hypot(self.x - other.x, self.y - other.y),
            abs(wrap_angle(self.theta - other.theta)),
        )

    def within(self, other: Pose2, max_m: float, max_rad: float) -> bool:
        """Whether ``other`` lies within ``max_m`` and ``max_rad`` of this pose."""
        dt, dr = self.distance_to(other)
        return dt <= max_m and dr <= max_rad
