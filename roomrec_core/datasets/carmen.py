"""Carmen laser logs with corrected poses, cut into station views with ground truth.

A ``FLASER`` line reads::

    FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp

where ``x y theta`` is the corrected (SLAM-optimized) pose of the laser in the world frame.
The beams span 180 degrees, counter-clockwise from the robot's right (-pi/2) to its left
(+pi/2). The exact sampling was settled by :func:`map_sharpness` (how few 5 cm cells the
aggregated map occupies; a wrong convention smears every wall) on the four buildings: the
first beam points exactly at -pi/2 and the step is 1 degree for 180/181 beams and 0.5 degree
for 360/361 beams (``fixed_step``). Centring 180 beams in 1-degree bins, or spreading them over
both ends, blurs the maps measurably, and so does any offset of +-0.25 degree; ``tests/real``
checks this on all four logs.

This module is the one place in ``roomrec_core`` that reads files.
"""

from __future__ import annotations

import gzip
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from roomrec_core import stations
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.stations import LaserScan2D, StationView

BeamConvention = Literal["fixed_step", "endpoints", "centred"]
BEAM_CONVENTIONS: tuple[BeamConvention, ...] = ("fixed_step", "endpoints", "centred")


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One ``FLASER`` reading.

    Attributes
    ----------
    ranges_m : ndarray, shape (n,)
        Beam ranges in metres, beam 0 pointing to the robot's right.
    world_from_scan : Pose2
        Corrected pose of the laser in the world frame.
    t_s : float
        Logger timestamp in seconds.
    """

    ranges_m: FloatArray
    world_from_scan: Pose2
    t_s: float


def beam_angles_rad(n_beams: int, *, convention: BeamConvention = "fixed_step") -> FloatArray:
    """Beam bearings in the laser frame, radians, shape (n_beams,), counter-clockwise.

    ``fixed_step`` (the logs' convention): beam ``i`` at ``-pi/2 + i pi / (n - n % 2)``, i.e. a
    1 or 0.5 degree step from the right. ``endpoints``: ``n`` beams from -pi/2 to +pi/2
    inclusive. ``centred``: beam ``i`` at ``-pi/2 + (i + 0.5) pi / n``.
    """
    if n_beams < 2:
        raise ValueError(f"a scan needs at least 2 beams, got {n_beams}")
    i = np.arange(n_beams, dtype=np.float64)
    if convention == "fixed_step":
        return -math.pi / 2 + i * math.pi / (n_beams - n_beams % 2)
    if convention == "endpoints":
        return -math.pi / 2 + i * math.pi / (n_beams - 1)
    if convention == "centred":
        return -math.pi / 2 + (i + 0.5) * math.pi / n_beams
    raise ValueError(f"convention must be one of {BEAM_CONVENTIONS}, got {convention!r}")


def _open_text(path: Path) -> Iterator[str]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="ascii", errors="replace") as fh:
        yield from fh


def read_scans(path: str | Path) -> list[LaserScan]:
    """All ``FLASER`` readings of a Carmen log (``.log`` or ``.log.gz``), in log order."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no Carmen log at {path}; pass the path of a *-corrected.log(.gz)")
    scans = []
    for line in _open_text(path):
        if not line.startswith("FLASER "):
            continue
        tok = line.split()
        n = int(tok[1])
        if len(tok) < n + 8:
            continue  # truncated last line
        ranges = np.asarray(tok[2 : 2 + n], dtype=np.float64)
        x, y, theta = (float(v) for v in tok[2 + n : 5 + n])
        t_s = float(tok[-1]) if len(tok) >= n + 11 else float(tok[8 + n])
        ranges.setflags(write=False)
        scans.append(LaserScan(ranges, Pose2(x, y, theta), t_s))
    if not scans:
        raise ValueError(f"{path} holds no FLASER lines; is it a Carmen laser log?")
    return scans


def scan_points(
    scan: LaserScan,
    *,
    max_range_m: float = 50.0,
    min_range_m: float = 0.05,
    convention: BeamConvention = "fixed_step",
) -> FloatArray:
    """Beam end points of shape (K, 2) in the laser frame, invalid and max-range beams dropped.

    Readings at or beyond ``max_range_m`` (no return; Carmen logs write 50, 80 or 81.9 m) and
    below ``min_range_m`` are dropped.
    """
    r = scan.ranges_m
    a = beam_angles_rad(len(r), convention=convention)
    keep = np.isfinite(r) & (r > min_range_m) & (r < max_range_m)
    r, a = r[keep], a[keep]
    return np.column_stack((r * np.cos(a), r * np.sin(a)))


def map_sharpness(
    scans: list[LaserScan],
    *,
    convention: BeamConvention,
    cell_size_m: float = 0.05,
    max_range_m: float = 8.0,
) -> float:
    """Occupied fine cells per beam end point of the aggregated world map (lower is sharper)."""
    pts = [
        s.world_from_scan.apply(scan_points(s, max_range_m=max_range_m, convention=convention))
        for s in scans
    ]
    world = np.concatenate(pts)
    cells = np.unique(np.floor(world / cell_size_m).astype(np.int64), axis=0)
    return len(cells) / max(len(world), 1)


def station_views(
    scans: list[LaserScan],
    *,
    spacing_m: float = 2.0,
    window_m: float = 3.0,
    view_range_m: float = 16.0,
    max_range_m: float = 50.0,
    convention: BeamConvention = "fixed_step",
    cell_size_m: float = CELL_SIZE_M,
) -> list[StationView]:
    """Cut a trajectory into station views with their true poses.

    The cut is :func:`roomrec_core.stations.station_views` (the one every reader uses) on the
    scans' beam end points (:func:`scan_points`) and corrected poses: a station every
    ``spacing_m`` of travel, the scans within ``window_m`` of travel pasted in the station
    frame, limited to ``view_range_m``, reduced to occupied cells. The default range of 16 m
    (the lasers reach 50 m or more) and the 3 m window give views of ~100-280 cells (median
    ~150): far walls are sampled sparsely, so the count grows slowly with range, while
    corridor segments cut at 8 m or pasted from 2 m of travel look alike far more often
    (measured on the four buildings: about three times as many wrong best fits at 8 m).

    Returns
    -------
    list of StationView
        One view per station, in trajectory order; ``points_xy`` are occupied-cell points,
        ``odometry`` the true motion between stations.
    """
    stream = [
        LaserScan2D(s.t_s, points_xy=scan_points(s, max_range_m=max_range_m, convention=convention))
        for s in scans
    ]
    return stations.station_views(
        stream,
        [s.world_from_scan for s in scans],
        spacing_m=spacing_m,
        window_m=window_m,
        view_range_m=view_range_m,
        cell_size_m=cell_size_m,
    )


def load_station_views(
    path: str | Path,
    *,
    spacing_m: float = 2.0,
    window_m: float = 3.0,
    view_range_m: float = 16.0,
) -> list[StationView]:
    """Read a Carmen log and cut it into station views (see :func:`station_views`)."""
    return station_views(
        read_scans(path), spacing_m=spacing_m, window_m=window_m, view_range_m=view_range_m
    )
