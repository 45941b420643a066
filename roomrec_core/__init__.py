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

__all__ = [
    "CELL_SIZE_M",
    "Candidate",
    "Decision",
    "Match",
    "Pose2",
    "RecognitionConfig",
    "RoomModel",
    "SegmentFilter",
    "decide",
    "match",
    "occupied_cells",
    "project_segments",
]
