"""Simulated rooms with vertical features, and the scans a stereo robot takes in them."""

from __future__ import annotations

from roomrec_core.sim.rooms import (
    Obstacle,
    SimRoom,
    VerticalFeature,
    make_building,
    make_room,
    random_pose_in,
    similar_rooms,
)
from roomrec_core.sim.scan import move_objects, remove_objects, scan, scan_segments

__all__ = [
    "Obstacle",
    "SimRoom",
    "VerticalFeature",
    "make_building",
    "make_room",
    "move_objects",
    "random_pose_in",
    "remove_objects",
    "scan",
    "scan_segments",
    "similar_rooms",
]
