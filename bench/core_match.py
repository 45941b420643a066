"""Benchmark of ``match`` on true pairs of a real log (intel), with Open3D side by side.

True pairs: two station views of the intel log whose true overlap is high (at least 80% of
the second view's cells within one cell of the first's under the corrected poses: the
``coverage`` of ``roomrec_eval.truth``). A match is
right when its pose is within 0.3 m / 3 degrees of the truth. The time is the wall time of
``match`` with the model's lookup already built (models are built once and matched many
times); the one-off cost of building a model's lookup is printed apart.

When ``open3d`` imports (optional extra), the same pairs go through FPFH features + RANSAC
+ point-to-point ICP on the same cell points, for comparison.
"""

from __future__ import annotations

import importlib
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from roomrec_core import Pose2, RoomModel, match
from roomrec_core.align import model_lines
from roomrec_core.datasets.carmen import StationView, load_station_views
from roomrec_core.fit import model_lookup
from roomrec_eval.truth import coverage

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
LOG = SHARED / "data" / "carmen" / "intel-corrected.log.gz"
MIN_OVERLAP = 0.8
MAX_PAIRS = 150
RIGHT_M = 0.3
RIGHT_RAD = math.radians(3.0)


def true_pairs(
    views: list[StationView], *, min_overlap: float = MIN_OVERLAP, max_pairs: int = MAX_PAIRS
) -> list[tuple[StationView, StationView, Pose2]]:
    """Pairs (model view, data view, true model_from_data) with high true overlap."""
    out = []
    for i, a in enumerate(views):
        for b in views[i + 1 :]:
            rel = a.world_from_scan.inverse() @ b.world_from_scan
            if math.hypot(rel.x, rel.y) > 16.0:
                continue
            if coverage(a, b) >= min_overlap:
                out.append((a, b, rel))
    rng = np.random.default_rng(0)
    if len(out) > max_pairs:
        out = [out[k] for k in sorted(rng.choice(len(out), max_pairs, replace=False))]
    return out


def _right(pose: Pose2, truth: Pose2) -> bool:
    dt, dr = pose.distance_to(truth)
    return dt <= RIGHT_M and dr <= RIGHT_RAD


def bench_roomrec(
    pairs: list[tuple[StationView, StationView, Pose2]],
) -> tuple[float, float, float]:
    """Share right, median wall-clock ms and median CPU ms of ``match`` over the pairs.

    The CPU time (``time.process_time``) is printed beside the wall time because the machine
    is shared: under load the wall time also counts the waits for a core.
    """
    models: dict[int, RoomModel] = {}
    build_s = []
    for a, _, _ in pairs:
        if a.index not in models:
            m = RoomModel.from_points(a.points_xy)
            t0 = time.perf_counter()
            model_lookup(m)
            model_lines(m)
            build_s.append(time.perf_counter() - t0)
            models[a.index] = m
    times, cpu, right = [], [], 0
    for a, b, truth in pairs:
        t0, c0 = time.perf_counter(), time.process_time()
        found = match(models[a.index], b.points_xy)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        right += found is not None and _right(found.pose, truth)
    print(f"  model preparation (once per model): median {1000 * np.median(build_s):.2f} ms")
    return right / len(pairs), 1000 * float(np.median(times)), 1000 * float(np.median(cpu))


def bench_open3d(
    pairs: list[tuple[StationView, StationView, Pose2]],
) -> tuple[float, float, float] | None:
    """Share right, median wall ms and median CPU ms of Open3D FPFH + RANSAC + ICP.

    ``None`` when open3d does not import.
    """
    try:
        o3d: Any = importlib.import_module("open3d")
    except ImportError:
        return None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    reg = o3d.pipelines.registration

    def cloud(xy: np.ndarray) -> Any:
        pc = o3d.geometry.PointCloud()
        pc.points = o3d.utility.Vector3dVector(np.column_stack((xy, np.zeros(len(xy)))))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.9, max_nn=30))
        return pc

    times, cpu, right = [], [], 0
    for a, b, truth in pairs:
        t0, c0 = time.perf_counter(), time.process_time()
        src, dst = cloud(b.points_xy), cloud(a.points_xy)
        param = o3d.geometry.KDTreeSearchParamHybrid(radius=1.5, max_nn=100)
        fs = reg.compute_fpfh_feature(src, param)
        fd = reg.compute_fpfh_feature(dst, param)
        ransac = reg.registration_ransac_based_on_feature_matching(
            src,
            dst,
            fs,
            fd,
            False,
            0.45,
            reg.TransformationEstimationPointToPoint(False),
            3,
            [reg.CorrespondenceCheckerBasedOnDistance(0.45)],
            reg.RANSACConvergenceCriteria(100000, 0.999),
        )
        icp = reg.registration_icp(
            src, dst, 0.3, ransac.transformation, reg.TransformationEstimationPointToPoint()
        )
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        m = np.asarray(icp.transformation)
        right += _right(Pose2(float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0])), truth)
    return right / len(pairs), 1000 * float(np.median(times)), 1000 * float(np.median(cpu))


def main() -> None:
    if not LOG.is_file():
        print(f"  skipped: {LOG} not found (../shared is absent)")
        return
    views = load_station_views(LOG, window_m=2.0)  # ~120-cell views, as the target states
    pairs = true_pairs(views)
    cells = [len(b.points_xy) for _, b, _ in pairs]
    print(
        f"  intel: {len(views)} station views, {len(pairs)} true pairs "
        f"(overlap >= {MIN_OVERLAP:.0%}), median {np.median(cells):.0f} cells a view"
    )
    share, ms, cpu_ms = bench_roomrec(pairs)
    print(
        f"  roomrec match: right {share:.1%} (0.3 m / 3 deg), median {ms:.2f} ms a match "
        f"(CPU {cpu_ms:.2f} ms)"
    )
    o3d = bench_open3d(pairs)
    if o3d is None:
        print("  open3d: not installed (optional extra `open3d`), comparison skipped")
        return
    o_share, o_ms, o_cpu = o3d
    print(
        f"  open3d FPFH+RANSAC+ICP: right {o_share:.1%}, median {o_ms:.2f} ms a match "
        f"(CPU {o_cpu:.2f} ms)"
    )
    print(f"  roomrec is {o_ms / ms:.1f}x faster (wall), {o_cpu / cpu_ms:.1f}x (CPU)")


if __name__ == "__main__":
    main()
