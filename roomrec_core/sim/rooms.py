"""Simulated rooms with vertical features (corners, door frames, windows, shelves, furniture)."""

from __future__ import annotations

from dataclasses import dataclass

from roomrec_core.geometry import FloatArray


@dataclass(frozen=True)
class VerticalFeature:
    """A vertical edge in the room frame: a corner, a door jamb, a shelf side.

    ``intensity`` (0..1) is the grey level of the surface just counter-clockwise of the
    edge as seen from inside the room (for the stereo renderer).
    """

    x_m: float
    y_m: float
    z_bottom_m: float
    z_top_m: float
    kind: str
    intensity: float = 0.5


@dataclass(frozen=True, eq=False)
class SimRoom:
    """A room: wall polygon (K, 2) counter-clockwise, height, and its vertical features."""

    walls_xy: FloatArray
    height_m: float
    features: tuple[VerticalFeature, ...]
    name: str = ""
