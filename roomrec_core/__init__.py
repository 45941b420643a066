"""roomrec_core: location recognition after MIT AI Memo 1186 (Braunegg, 1989).

Pure library: arrays and frozen dataclasses in and out; no database, no web.
"""

from roomrec_core.features import SegmentFilter, project_segments
from roomrec_core.geometry import Pose2
from roomrec_core.grid import CELL_SIZE_M, occupied_cells
from roomrec_core.model import RoomModel
from roomrec_core.recognize import (
    Candidate,
    Decision,
    Match,
    RecognitionConfig,
    decide,
    match,
)
from roomrec_core.stations import LaserScan2D, StationView, interpolate_poses, station_views

__all__ = [
    "CELL_SIZE_M",
    "Candidate",
    "Decision",
    "LaserScan2D",
    "Match",
    "Pose2",
    "RecognitionConfig",
    "RoomModel",
    "SegmentFilter",
    "StationView",
    "decide",
    "interpolate_poses",
    "match",
    "occupied_cells",
    "project_segments",
    "station_views",
]
