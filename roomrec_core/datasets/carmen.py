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

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import CELL_SIZE_M, occupied_cells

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


@dataclass(frozen=True, eq=False)
class StationView:
    """Laser points around one station of the trajectory, in the station's own frame.

    Attributes
    ----------
    points_xy : ndarray, shape (N, 2)
        Groundplane points (metres) in the station frame (REP-103: x forward, y left).
    world_from_scan : Pose2
        True (corrected) pose of the station frame in the world frame.
    t_s : float
        Timestamp of the station's scan, seconds.
    index : int
        Position of the station along the log (0, 1, 2, ...).
    """

    points_xy: FloatArray
    world_from_scan: Pose2
    t_s: float
    index: int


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

    Stations are placed every ``spacing_m`` of travel along the trajectory (at the scan
    nearest that arc length). A view pastes together the scans taken within ``window_m`` of
    travel before or after the station (a turn on the spot costs no travel, so all of its scans
    count), expressed in the station frame and limited to ``view_range_m`` around the station,
    then reduced to occupied cells. The default range of 16 m (the lasers reach 50 m or more)
    and the 3 m window give views of ~100-280 cells (median ~150): far walls are sampled
    sparsely, so the count grows slowly with range, while corridor segments cut at 8 m or
    pasted from 2 m of travel look alike far more often (measured on the four buildings:
    about three times as many wrong best fits at 8 m).

    Returns
    -------
    list of StationView
        One view per station, in trajectory order; ``points_xy`` are occupied-cell points.
    """
    if spacing_m <= 0 or window_m < 0 or view_range_m <= 0:
        raise ValueError("spacing_m and view_range_m must be positive and window_m >= 0")
    poses = np.array([[s.world_from_scan.x, s.world_from_scan.y] for s in scans])
    step = np.hypot(*np.diff(poses, axis=0).T) if len(scans) > 1 else np.zeros(0)
    arc_m = np.concatenate(([0.0], np.cumsum(step)))
    local = [scan_points(s, max_range_m=max_range_m, convention=convention) for s in scans]

    views: list[StationView] = []
    targets = np.arange(0.0, arc_m[-1] + 1e-9, spacing_m)
    station_ids = np.unique(np.searchsorted(arc_m, targets).clip(0, len(scans) - 1))
    for k, i in enumerate(station_ids):
        station = scans[int(i)].world_from_scan
        station_from_world = station.inverse()
        near = np.flatnonzero(np.abs(arc_m - arc_m[i]) <= window_m)
        chunks = []
        for j in near:
            world = scans[int(j)].world_from_scan.apply(local[int(j)])
            chunks.append(station_from_world.apply(world))
        pts = np.concatenate(chunks) if chunks else np.empty((0, 2))
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= view_range_m]
        cells = occupied_cells(pts, cell_size_m=cell_size_m)
        cells.setflags(write=False)
        views.append(StationView(cells, station, scans[int(i)].t_s, k))
    return views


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
