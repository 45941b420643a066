"""Issue 13's done-when: real bags replay as ``roomrec eval replay`` replays their log (slow).

Bags are written with rosbags' own writers (rosbag1, rosbag2 SQLite3, rosbag2 MCAP) from the
committed intel log, with ``LaserScan`` and ``Odometry`` messages at the log's times and the
corrected poses on a ground-truth topic (``Odometry``, ``PoseWithCovarianceStamped``,
``PoseStamped``). Each goes through ``roomrec eval bag`` (:func:`replay_bag`: read, cut, a
fresh daemon over HTTP, every answer checked against the truth), the log through ``roomrec
eval replay`` (:func:`replay`, the function the command runs), and the two must answer every
view alike: the same outcome, the same room, the same pose to 1e-4 m and rad, 0 wrong. The
MCAP bag is replayed on the log's first 100 views, which take in two merges (measured: the
merge job merges after views 40 and 100; 8 merges in all 250), so that the merges, the rooms
and the recall are compared too; the other two formats on their first 50 views. Each is held
against the log replay of its first 100 views (each answer depends on the scans before it
only, and the merge job runs at the same scans). (The whole log, 250 views, takes 4-5 times
as long as its first 100: the later views search more rooms.)

The two runs get the same inputs:

- **The views.** A ``LaserScan`` carries float32 ranges and angles: a beam end point moves by
  up to ~7e-6 m (50 m times float32's 6e-8 relative rounding, in range and in bearing), which
  sends the few points lying that close to a cell's edge into the next cell (measured: 39 of
  the 250 views of the log differ by one to three cells). So the test first writes a copy of
  the log without the beams that land within ``EDGE_M`` (1e-5 m) of a cell edge, or of the
  16 m range limit, in some view (0.3 % of the beams, their range set to 0, which both readers
  drop): the log and its bags then give the same views, cell for cell, to 1e-5 m. (On the
  log as committed, measured once: 249 of the 250 answers agree; view 244, recognized from
  the log, founds a new room from the bag.)
- **The odometry.** ``eval replay --odometry`` simulates it from the corrected poses with
  noise; the bags' ``Odometry`` messages are the corrected poses. The replay runs with no
  noise and the bags with their own odometry: the same motions to 1e-12.
- **The clock and the merges.** Both send the log's times as ``taken_at`` (no station falls on
  a scan whose time the bag had to move forward) and run the merge job every 20 views; two
  replays of the same views answer alike (measured: identical answers, poses and merges).
"""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from roomrec_core.datasets.carmen import (
    LaserScan,
    beam_angles_rad,
    load_station_views,
    read_scans,
)
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.stations import travelled_m
from roomrec_eval.bag_eval import read_truth_views, replay_bag
from roomrec_eval.carmen_bag import (
    ODOM_TYPE,
    POSE_COV_TYPE,
    POSE_TYPE,
    RANGE_MAX_M,
    RANGE_MIN_M,
    BagFormat,
    write_bag,
)
from roomrec_eval.replay import Answer, ReplayReport, replay

pytest.importorskip("rosbags")

EDGE_M = 1e-5  # over the float32 rounding of a beam end point within 50 m (~7e-6 m)
POSE_TOL = 1e-4  # m and rad: poses fit to the same cells, their points 1e-5 m apart
PREFIX = 50
MERGES_PREFIX = 100  # the views up to the second merge (the log replay's reference)
TRUTH = "/ground_truth"
# format, truth message type, views replayed
CASES: list[tuple[BagFormat, str, int]] = [
    ("mcap", POSE_TYPE, MERGES_PREFIX),
    ("rosbag1", ODOM_TYPE, PREFIX),
    ("sqlite3", POSE_COV_TYPE, PREFIX),
]


def _beams_near_an_edge(
    scans: list[LaserScan],
    *,
    spacing_m: float = 2.0,
    window_m: float = 3.0,
    view_range_m: float = 16.0,
) -> list[np.ndarray]:
    """Per scan, the beams whose end point lies within ``EDGE_M`` of a cell edge or of the
    range limit in some station view (the cut of :func:`roomrec_core.stations.station_views`
    with the eval's parameters), or whose range is within ``EDGE_M`` of the readers' limits."""
    poses = [s.world_from_scan for s in scans]
    arc_m = travelled_m(poses)
    targets = np.arange(0.0, arc_m[-1] + 1e-9, spacing_m)
    stations = np.unique(np.searchsorted(arc_m, targets).clip(0, len(scans) - 1))
    points, near = [], []
    for s in scans:
        r = np.asarray(s.ranges_m)
        a = beam_angles_rad(len(r))
        points.append(np.column_stack((r * np.cos(a), r * np.sin(a))))
        near.append((np.abs(r - RANGE_MIN_M) < EDGE_M) | (np.abs(r - RANGE_MAX_M) < EDGE_M))
    for i in stations:
        for j in np.flatnonzero(np.abs(arc_m - arc_m[i]) <= window_m):
            q = (poses[i].inverse() @ poses[j]).apply(points[j])
            frac = q / CELL_SIZE_M - np.floor(q / CELL_SIZE_M)
            edge = np.any(np.minimum(frac, 1 - frac) * CELL_SIZE_M < EDGE_M, axis=1)
            rim = np.abs(np.hypot(q[:, 0], q[:, 1]) - view_range_m) < EDGE_M
            near[j] |= edge | rim
    return near


def _write_float32_safe_log(log: Path, out: Path) -> float:
    """Copy ``log`` with the beams near an edge set to range 0; returns the share dropped."""
    scans = read_scans(log)
    near = _beams_near_an_edge(scans)
    k, lines = 0, []
    with gzip.open(log, "rt") as f:
        for line in f:
            tok = line.split()
            if tok[:1] == ["FLASER"] and len(tok) >= int(tok[1]) + 8:  # as read_scans reads
                for b in np.flatnonzero(near[k]):
                    tok[2 + b] = "0.0"
                line, k = " ".join(tok) + "\n", k + 1
            lines.append(line)
    assert k == len(scans)
    with gzip.open(out, "wt") as f:
        f.writelines(lines)
    return sum(int(n.sum()) for n in near) / sum(len(n) for n in near)


@pytest.fixture(scope="module")
def safe_log(intel_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("log") / "intel-float32-safe.log.gz"
    dropped = _write_float32_safe_log(intel_log, out)
    assert 0 < dropped < 0.01
    return out


@pytest.fixture(scope="module")
def bags(safe_log: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root, scans = tmp_path_factory.mktemp("bags"), read_scans(safe_log)
    return {
        fmt: write_bag(
            root / ("intel.bag" if fmt == "rosbag1" else f"intel-{fmt}"),
            scans,
            fmt=fmt,
            truth_topic=TRUTH,
            truth_type=truth_type,
        )
        for fmt, truth_type, _ in CASES
    }


@pytest.fixture(scope="module")
def log_replay(safe_log: Path) -> ReplayReport:
    """``roomrec eval replay LOG --odometry`` with the odometry's noise set to none, on the
    first ``MERGES_PREFIX`` views."""
    return replay(
        safe_log,
        odometry=True,
        odometry_noise=0.0,
        odometry_noise_rad_per_m=0.0,
        max_views=MERGES_PREFIX,
    )


@pytest.mark.parametrize("fmt", [fmt for fmt, _, _ in CASES])
def test_a_bag_gives_the_logs_views(fmt: str, bags: dict[str, Path], safe_log: Path) -> None:
    got = read_truth_views(bags[fmt], truth_topic=TRUTH)
    want = load_station_views(safe_log)
    assert len(got) == len(want) == 250
    for g, w in zip(got, want, strict=True):
        assert g.points_xy.shape == w.points_xy.shape, g.index
        assert_allclose(g.points_xy, w.points_xy, atol=EDGE_M, rtol=0)
        assert g.world_from_scan.distance_to(w.world_from_scan) == pytest.approx((0, 0), abs=1e-9)
        assert g.t_s == pytest.approx(w.t_s, abs=1e-6)
        if w.odometry is not None:
            assert g.odometry is not None
            assert g.odometry.distance_to(w.odometry) == pytest.approx((0, 0), abs=1e-9)


def _same_answer(got: Answer, want: Answer) -> bool:
    if (got.view, got.outcome, got.room_id) != (want.view, want.outcome, want.room_id):
        return False
    if got.pose is None or want.pose is None:
        return got.pose is want.pose
    error_m, error_rad = got.pose.distance_to(want.pose)
    return error_m <= POSE_TOL and error_rad <= POSE_TOL


@pytest.mark.slow
@pytest.mark.parametrize(("fmt", "views"), [(fmt, views) for fmt, _, views in CASES], ids=str)
def test_a_bag_replays_as_its_log_does(
    fmt: str, views: int, bags: dict[str, Path], log_replay: ReplayReport
) -> None:
    report = replay_bag(bags[fmt], truth_topic=TRUTH, max_views=views)
    want = log_replay.answers[:views]
    assert len(report.answers) == len(want) == views
    differ = [(g, w) for g, w in zip(report.answers, want, strict=True) if not _same_answer(g, w)]
    assert differ == []
    assert report.wrong == () and log_replay.wrong == ()
    assert {"new_room", "recognized"} <= {a.outcome for a in want}  # both kinds compared
    if views == len(log_replay.answers):  # the same drive: its merges and rooms too
        assert (report.merges, report.false_merges) == (log_replay.merges, 0)
        assert report.merges > 0
        assert report.rooms == log_replay.rooms
        assert math.isclose(report.recall, log_replay.recall)
