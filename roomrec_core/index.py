"""Cheap pose-invariant pre-ranking of rooms for lost mode.

Placeholder until the real index lands: keeps every room (the full loop).
"""

from __future__ import annotations

from collections.abc import Mapping

from numpy.typing import ArrayLike

from roomrec_core.model import RoomModel


def prerank(models: Mapping[int, RoomModel], data_points_xy: ArrayLike, *, keep: int) -> list[int]:
    """Room ids worth the full fit, most promising first (at most ``keep`` of them)."""
    return list(models)[:keep]
