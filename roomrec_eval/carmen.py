"""``roomrec eval carmen LOG``: recognition quality on a real Carmen log.

The log is cut into station views every ``spacing_m`` of travel; the first half become room
models (one per view, each in its own station frame), the second half are lost-mode queries
decided against all of them. The corrected poses give the truth: the true pose of a query in
a model's frame is ``world_from_model^-1 @ world_from_query``.

With ``protocol="leave-out"`` instead, every other view is a query and every view is a model
except the query's own neighbours along the trajectory (``neighbour_views`` on each side: at
2 m spacing and 3 m of travel a view shares raw scans with them). This also asks about places
visited only once and puts far more look-alike views among the candidates: a harsher test.

A query *has a true match* when some model covers at least 70% of its cells under the true
poses. A recognition is *true* when the recognized model covers the query's place (at least
half of its cells under the truth) and the pose is within 0.5 m / 5 degrees of the truth
(both defined in :mod:`roomrec_eval.truth`); any other recognition is *false*. A different
station that covers the same place is a true recognition when its pose is right.

With ``look_alikes`` (the default), the models' look-alikes are found first, as the daemon's
merge job finds them (:func:`roomrec_core.look_alikes.find_look_alikes`), and ``decide`` asks
each lost query to tell its room from them. The map that says whether two models' fit is the
same place or only alike is the model views' corrected poses (a robot's map relates its rooms
by the edges it drove). In the leave-out protocol a query's excluded neighbours are no
candidates, so their look-alike entries are ignored.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from roomrec_core import RoomModel, decide
from roomrec_core.datasets.carmen import StationView, load_station_views
from roomrec_core.geometry import Pose2
from roomrec_core.look_alikes import find_look_alikes
from roomrec_core.same_place import RoomMap
from roomrec_eval.truth import (
    COVERS_PLACE,
    TRUE_MATCH_COVERAGE,
    coverage,
    error_is_wrong,
    pose_error,
)


@dataclass(frozen=True)
class QueryResult:
    """One query's decision against the truth."""

    index: int
    outcome: str
    room_id: int | None
    has_true_match: bool
    correct: bool | None
    error_m: float
    error_rad: float


@dataclass(frozen=True)
class CarmenReport:
    """The evaluation of one log.

    Attributes
    ----------
    log : str
    models, queries, with_true_match : int
        Model views, query views, queries some model covers to 70% under the truth.
    recognized, false_recognitions, ambiguous, unrecognized : int
        Outcomes over all queries (``recognized`` counts the true recognitions only).
    recognized_with_true_match, missed : int
        True recognitions and non-recognitions among the queries with a true match.
    pose_error_median_m, pose_error_max_m, pose_error_median_rad, pose_error_max_rad : float
        Pose errors of the true recognitions (nan when there are none).
    results : tuple of QueryResult
    seconds : float
        Wall time of the decisions.
    """

    log: str
    models: int
    queries: int
    with_true_match: int
    recognized: int
    false_recognitions: int
    ambiguous: int
    unrecognized: int
    recognized_with_true_match: int
    missed: int
    pose_error_median_m: float
    pose_error_max_m: float
    pose_error_median_rad: float
    pose_error_max_rad: float
    results: tuple[QueryResult, ...]
    seconds: float

    @property
    def recall(self) -> float:
        """Share of the queries with a true match that were truly recognized."""
        if not self.with_true_match:
            return 0.0
        return self.recognized_with_true_match / self.with_true_match


def _split(
    views: list[StationView],
    protocol: Literal["split", "leave-out"],
    max_queries: int | None,
) -> tuple[list[StationView], list[StationView]]:
    """The model views and the query views of ``protocol``, at most ``max_queries`` of those."""
    if protocol == "split":
        model_views, query_views = views[: len(views) // 2], views[len(views) // 2 :]
    elif protocol == "leave-out":
        model_views, query_views = views, views[::2]
    else:
        raise ValueError(f"protocol must be 'split' or 'leave-out', got {protocol!r}")
    if max_queries is not None and max_queries < len(query_views):
        pick = np.linspace(0, len(query_views) - 1, max_queries).round().astype(int)
        query_views = [query_views[i] for i in np.unique(pick)]
    return model_views, query_views


def _judge(
    query: StationView,
    candidates: Mapping[int, RoomModel],
    by_id: Mapping[int, StationView],
    threshold: float,
    keep: int,
    options: Mapping[str, Any],
) -> QueryResult:
    """Decide one query against ``candidates`` and check the decision against the truth."""
    cov = {i: coverage(by_id[i], query) for i in candidates}
    has_true = max(cov.values(), default=0.0) >= TRUE_MATCH_COVERAGE
    d = decide(candidates, query.points_xy, threshold, prerank_keep=keep, **options)
    correct: bool | None = None
    err_m = err_rad = math.nan
    if d.outcome == "recognized" and d.room_id is not None and d.match is not None:
        truth: Pose2 = by_id[d.room_id].world_from_scan.inverse() @ query.world_from_scan
        err_m, err_rad = pose_error(d.match.pose, truth)
        correct = cov[d.room_id] >= COVERS_PLACE and not error_is_wrong(err_m, err_rad)
    return QueryResult(query.index, d.outcome, d.room_id, has_true, correct, err_m, err_rad)


def _report(
    log: str | Path, n_models: int, results: list[QueryResult], seconds: float
) -> CarmenReport:
    """Count the outcomes and the pose errors of the true recognitions."""
    true_rec = [r for r in results if r.correct is True]
    errs_m = np.array([r.error_m for r in true_rec])
    errs_rad = np.array([r.error_rad for r in true_rec])
    nan = math.nan
    return CarmenReport(
        log=Path(log).name,
        models=n_models,
        queries=len(results),
        with_true_match=sum(r.has_true_match for r in results),
        recognized=len(true_rec),
        false_recognitions=sum(r.correct is False for r in results),
        ambiguous=sum(r.outcome == "ambiguous" for r in results),
        unrecognized=sum(r.outcome == "unrecognized" for r in results),
        recognized_with_true_match=sum(r.correct is True and r.has_true_match for r in results),
        missed=sum(r.has_true_match and r.correct is None for r in results),
        pose_error_median_m=float(np.median(errs_m)) if len(errs_m) else nan,
        pose_error_max_m=float(errs_m.max()) if len(errs_m) else nan,
        pose_error_median_rad=float(np.median(errs_rad)) if len(errs_rad) else nan,
        pose_error_max_rad=float(errs_rad.max()) if len(errs_rad) else nan,
        results=tuple(results),
        seconds=seconds,
    )


def evaluate(
    log: str | Path,
    *,
    spacing_m: float = 2.0,
    view_range_m: float = 16.0,
    window_m: float = 3.0,
    threshold: float = 0.7,
    prerank_keep: int | None = None,
    max_queries: int | None = None,
    progress: Callable[[str], None] | None = None,
    decide_options: dict[str, Any] | None = None,
    protocol: Literal["split", "leave-out"] = "split",
    neighbour_views: int = 2,
    look_alikes: bool = True,
) -> CarmenReport:
    """Run the lost-mode evaluation on one log (see the module docstring).

    Parameters
    ----------
    log : path
        A ``*-corrected.log(.gz)``.
    spacing_m, view_range_m, window_m : float
        Station spacing, view range and travel window of the station views
        (see :func:`~roomrec_core.datasets.carmen.station_views`).
    threshold : float
        Recognition threshold passed to ``decide``.
    prerank_keep : int, optional
        Rooms kept by the pre-ranking index; ``None`` fits every model (the full loop).
    max_queries : int, optional
        Evaluate only this many queries, evenly spread over the queries.
    protocol : {"split", "leave-out"}
        First half models and second half queries, or every other view a query against
        all views but its ``neighbour_views`` neighbours on either side.
    progress : callable, optional
        Receives a progress line now and then.
    look_alikes : bool
        Find the models' look-alikes first and hand them to ``decide`` (module notes).
    """
    views = load_station_views(
        log, spacing_m=spacing_m, window_m=window_m, view_range_m=view_range_m
    )
    model_views, query_views = _split(views, protocol, max_queries)
    models = {v.index: RoomModel.from_points(v.points_xy) for v in model_views}
    by_id = {v.index: v for v in model_views}
    keep = len(models) if prerank_keep is None else prerank_keep
    options = dict(decide_options or {})
    if look_alikes:
        world_from_model = {v.index: v.world_from_scan for v in model_views}
        options["look_alikes"] = find_look_alikes(models, building_from_room=world_from_model)
        options["room_map"] = RoomMap(world_from_model)
    results = []
    t0 = time.perf_counter()
    for n, q in enumerate(query_views):
        candidates = models
        if protocol == "leave-out":
            candidates = {i: m for i, m in models.items() if abs(i - q.index) > neighbour_views}
        results.append(_judge(q, candidates, by_id, threshold, keep, options))
        if progress is not None and (n + 1) % 10 == 0:
            progress(f"{Path(log).name}: {n + 1}/{len(query_views)} queries")
    return _report(log, len(models), results, time.perf_counter() - t0)


def format_report(r: CarmenReport) -> str:
    """The report as a few aligned lines."""
    return "\n".join(
        [
            f"log                          {r.log}",
            f"models                       {r.models}",
            f"queries                      {r.queries}",
            f"queries with a true match    {r.with_true_match}",
            f"true recognitions            {r.recognized} "
            f"({r.recognized_with_true_match} of the true-match queries, recall {r.recall:.2f})",
            f"false recognitions           {r.false_recognitions}",
            f"ambiguous                    {r.ambiguous}",
            f"unrecognized                 {r.unrecognized}",
            f"missed (true match, not rec) {r.missed}",
            f"pose error median / max      {r.pose_error_median_m:.3f} / "
            f"{r.pose_error_max_m:.3f} m, "
            f"{math.degrees(r.pose_error_median_rad):.2f} / "
            f"{math.degrees(r.pose_error_max_rad):.2f} deg",
            f"time                         {r.seconds:.1f} s "
            f"({1000 * r.seconds / max(r.queries, 1):.0f} ms a query)",
        ]
    )


def add_parser(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("carmen", help="evaluate on a Carmen log")
    p.add_argument("log", help="path to a *-corrected.log(.gz)")
    p.add_argument("--spacing-m", type=float, default=2.0, help="station spacing (m)")
    p.add_argument("--view-range-m", type=float, default=16.0, help="station view range (m)")
    p.add_argument("--window-m", type=float, default=3.0, help="travel pasted into a view (m)")
    p.add_argument("--threshold", type=float, default=0.7, help="recognition threshold")
    p.add_argument(
        "--prerank-keep",
        type=int,
        default=None,
        help="rooms the lost-mode index keeps (default: fit every model)",
    )
    p.add_argument("--max-queries", type=int, default=None, help="evaluate fewer queries")
    p.add_argument(
        "--protocol",
        choices=("split", "leave-out"),
        default="split",
        help="split: first half models, second half queries; leave-out: every other view "
        "against all views but its trajectory neighbours",
    )
    p.add_argument(
        "--no-look-alikes",
        dest="look_alikes",
        action="store_false",
        help="do not find the models' look-alikes first (decide without step 5)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    report = evaluate(
        args.log,
        spacing_m=args.spacing_m,
        view_range_m=args.view_range_m,
        window_m=args.window_m,
        threshold=args.threshold,
        prerank_keep=args.prerank_keep,
        max_queries=args.max_queries,
        protocol=args.protocol,
        look_alikes=args.look_alikes,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(format_report(report))
    return 0
