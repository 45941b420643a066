"""Readers of real logs: the only file I/O in ``roomrec_core``."""

from roomrec_core.datasets.carmen import (
    LaserScan,
    StationView,
    load_station_views,
    read_scans,
    station_views,
)

__all__ = ["LaserScan", "StationView", "load_station_views", "read_scans", "station_views"]
