"""``roomrec eval duplicates LOG``: the duplicate-merge job on a real Carmen log.

Every station view of the log (every 2 m of travel) founds a room of its own, as if the
robot had recognized none of the places it came back to: the worst case for the merge job.
The job's core step (:func:`~roomrec_core.duplicates.find_duplicates`, then
:func:`~roomrec_core.duplicates.merge_duplicate` for each pair) runs round after round, as
the daemon's scheduled job would, until a round merges nothing.

The corrected poses give the truth. A room's frame is the frame of the view that founded it,
so a merge's true ``survivor_from_absorbed`` is ``world_from_survivor^-1 @
world_from_absorbed``; a merge whose transform is off by more than 0.5 m / 5 degrees
(:mod:`roomrec_eval.truth`) is a *false merge* (it corrupts the map). What is left unmerged
is counted as the pairs of final rooms that still overlap under the truth (70 % of the
smaller one's points within one cell).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from roomrec_core import RoomModel
from roomrec_core.datasets.carmen import load_station_views
from roomrec_core.duplicates import find_duplicates, merge_duplicate
from roomrec_core.geometry import Pose2
from roomrec_eval.truth import error_is_wrong, pose_error

LEFT_OVERLAP = 0.7


@dataclass(frozen=True)
class Round:
    """One run of the merge step: merges made, and how many of them were false."""

    merges: int
    false_merges: int
    seconds: float


@dataclass(frozen=True)
class DuplicatesReport:
    """The merge job's evaluation on one log.

    Attributes
    ----------
    log : str
    rooms_before, rooms_after : int
        One room per view before the first round; rooms left after the last.
    rounds : tuple of Round
    max_error_m, max_error_rad : float
        Largest transform error of the right merges (nan when none).
    left_pairs : int
        Pairs of final rooms that still overlap under the truth (merges the job missed).
    largest_room_views : int
        Views merged into the largest final room.
    """

    log: str
    rooms_before: int
    rooms_after: int
    rounds: tuple[Round, ...]
    max_error_m: float
    max_error_rad: float
    left_pairs: int
    largest_room_views: int

    @property
    def merges(self) -> int:
        return sum(r.merges for r in self.rounds)

    @property
    def false_merges(self) -> int:
        return sum(r.false_merges for r in self.rounds)

    @property
    def seconds(self) -> float:
        return sum(r.seconds for r in self.rounds)


def _overlap(a: RoomModel, b: RoomModel, a_from_b: Pose2, radius_m: float = 0.3) -> float:
    """Share of the smaller model's points with a partner in the other under ``a_from_b``."""
    b_in_a = a_from_b.apply(b.points_xy)
    d_b, _ = cKDTree(a.points_xy).query(b_in_a, distance_upper_bound=radius_m)
    d_a, _ = cKDTree(b_in_a).query(a.points_xy, distance_upper_bound=radius_m)
    small = min(len(a), len(b))
    return min(1.0, np.isfinite(d_b).sum() / small, np.isfinite(d_a).sum() / small)


def evaluate(
    log: str | Path,
    *,
    spacing_m: float = 2.0,
    view_range_m: float = 16.0,
    window_m: float = 3.0,
    max_rounds: int = 10,
    progress: Callable[[str], None] | None = None,
) -> DuplicatesReport:
    """Run the merge job to completion on one log (see the module docstring)."""
    views = load_station_views(
        log, spacing_m=spacing_m, window_m=window_m, view_range_m=view_range_m
    )
    rooms = {v.index: RoomModel.from_points(v.points_xy) for v in views}
    world_from_room = {v.index: v.world_from_scan for v in views}
    n_views = {v.index: 1 for v in views}
    rounds: list[Round] = []
    errors: list[tuple[float, float]] = []
    for k in range(max_rounds):
        t0 = time.perf_counter()
        pairs = find_duplicates(rooms)
        false = 0
        for p in pairs:
            truth = world_from_room[p.survivor_id].inverse() @ world_from_room[p.absorbed_id]
            err_m, err_rad = pose_error(p.survivor_from_absorbed, truth)
            if error_is_wrong(err_m, err_rad):
                false += 1
            else:
                errors.append((err_m, err_rad))
            survivor, absorbed = rooms[p.survivor_id], rooms.pop(p.absorbed_id)
            rooms[p.survivor_id] = merge_duplicate(survivor, absorbed, p)
            n_views[p.survivor_id] += n_views.pop(p.absorbed_id)
        rounds.append(Round(len(pairs), false, time.perf_counter() - t0))
        if progress is not None:
            progress(
                f"{Path(log).name}: round {k + 1}: {len(pairs)} merges ({false} false), "
                f"{len(rooms)} rooms left"
            )
        if not pairs:
            break

    ids = sorted(rooms)
    left = sum(
        _overlap(rooms[a], rooms[b], world_from_room[a].inverse() @ world_from_room[b])
        >= LEFT_OVERLAP
        for n, a in enumerate(ids)
        for b in ids[n + 1 :]
    )
    err = np.array(errors).reshape(-1, 2)
    nan = math.nan
    return DuplicatesReport(
        log=Path(log).name,
        rooms_before=len(views),
        rooms_after=len(rooms),
        rounds=tuple(rounds),
        max_error_m=float(err[:, 0].max()) if len(err) else nan,
        max_error_rad=float(err[:, 1].max()) if len(err) else nan,
        left_pairs=int(left),
        largest_room_views=max(n_views.values()),
    )


def format_report(r: DuplicatesReport) -> str:
    """The report as a few aligned lines."""
    per_round = ", ".join(str(x.merges) for x in r.rounds)
    return "\n".join(
        [
            f"log                          {r.log}",
            f"rooms (one per view)         {r.rooms_before} -> {r.rooms_after} "
            f"after {len(r.rounds)} rounds",
            f"merges                       {r.merges} (per round: {per_round})",
            f"false merges                 {r.false_merges}",
            f"transform error max          {r.max_error_m:.3f} m, "
            f"{math.degrees(r.max_error_rad):.2f} deg",
            f"overlapping pairs left       {r.left_pairs}",
            f"views in the largest room    {r.largest_room_views}",
            f"time                         {r.seconds:.1f} s",
        ]
    )


def add_parser(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "duplicates", help="run the duplicate-merge job on a Carmen log, one room per view"
    )
    p.add_argument("log", help="path to a *-corrected.log(.gz)")
    p.add_argument("--spacing-m", type=float, default=2.0, help="station spacing (m)")
    p.add_argument("--max-rounds", type=int, default=10, help="merge rounds at most")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    report = evaluate(
        args.log,
        spacing_m=args.spacing_m,
        max_rounds=args.max_rounds,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(format_report(report))
    return 0
