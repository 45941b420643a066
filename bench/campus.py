"""Lost mode at campus scale: ``decide`` over 1,000, 10,000 and 100,000 realistic rooms.

Run with ``python -m bench campus``. Environment: ``ROOMREC_BENCH_CAMPUS_QUERIES`` (queries
per block, default 40), ``ROOMREC_BENCH_CAMPUS_FULL`` (queries that also run the full loop
over every room: default 8 at 1,000 rooms, a quarter of that at 10,000; none at 100,000),
``ROOMREC_BENCH_CAMPUS_SIZES`` (default ``1000,10000,100000``). Skipped with a message when
``../shared/data/carmen`` is absent.

Rooms
-----
The real rooms are the station views of the four Carmen logs (views every 2 m, 16 m of
range, 3 m of travel, as ``roomrec eval carmen``): the first half of each log are room
models, one per view. The rest of each block are distractors made from real views (of
either half): mirrored (so that none is the same place as its source), turned and moved
at random, thinned (70-95 % of the cells kept) and jittered (3 cm), then made a model like
any view. The blocks grow into each other (the 10,000 hold the 1,000), so the index is
updated in place between blocks, as the daemon's is.

Queries
-------
Views of the second halves that ``decide`` recognizes right against their own building
alone (right room covering the place, pose within 0.5 m / 5 degrees: ``roomrec_eval.truth``),
evenly spread over the buildings. A query is right in a block when ``decide`` over every
room of the block gives the same kind of right answer.

What is printed
---------------
Per block: median and 90th percentile of the ``decide`` wall time and its median CPU
time (the machine is shared), the index update time, the share of queries still right
(recall against "own building alone"), on the first few queries the full loop (every
model fitted) and the ratio of the two recalls, how often the descriptor stage kept the
room the own-building decision chose, where each missed query's own-building room fell out
(not in stage zero's pool; in it but not among the rooms the index hands to the full fit;
handed on, yet another room fitted as well or better), and memory: the models and the
index as traced by ``tracemalloc`` (numpy arrays) plus the descriptor graph's own size
(``faiss`` allocates outside Python), and the growth of the process's resident memory.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import statistics
import tempfile
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import roomrec_core
from roomrec_core.datasets.carmen import StationView, load_station_views
from roomrec_core.geometry import Pose2
from roomrec_core.grid import CELL_SIZE_M, occupied_cells
from roomrec_core.index import RoomIndex, index_for
from roomrec_core.model import RoomModel
from roomrec_core.recognize import DEFAULT_RECOGNITION, Decision, decide
from roomrec_eval.truth import COVERS_PLACE, coverage, error_is_wrong, pose_error

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "carmen"
LOGS = ("intel", "aces", "csail", "freiburg-101")
THRESHOLD = 0.7
ID_STRIDE = 1_000_000  # room id = building * ID_STRIDE + view index; distractors above


@dataclass(frozen=True)
class Query:
    view: StationView
    building: int
    room_id: int  # the room the own-building decision recognized


@dataclass
class Campus:
    views: dict[int, StationView]  # real room id -> its view (the truth of the models)
    models: dict[int, RoomModel]
    sources: list[StationView]  # every view, the distractors' sources
    queries: list[Query]


def _right(dec: Decision, query: StationView, views: dict[int, StationView]) -> bool:
    if dec.outcome != "recognized" or dec.match is None or dec.room_id not in views:
        return False
    model_view = views[dec.room_id]
    truth: Pose2 = model_view.world_from_scan.inverse() @ query.world_from_scan
    if coverage(model_view, query) < COVERS_PLACE:
        return False
    return not error_is_wrong(*pose_error(dec.match.pose, truth))


def load_campus(n_queries: int) -> Campus:
    """The real rooms of the four logs and the queries each building alone gets right."""
    views: dict[int, StationView] = {}
    models: dict[int, RoomModel] = {}
    sources: list[StationView] = []
    per_building: list[list[Query]] = []
    for b, log in enumerate(LOGS):
        all_views = load_station_views(DATA / f"{log}-corrected.log.gz")
        sources += all_views
        half = len(all_views) // 2
        own = {b * ID_STRIDE + v.index: v for v in all_views[:half]}
        views |= own
        models |= {rid: RoomModel.from_points(v.points_xy) for rid, v in own.items()}
        right = [Query(q, b, rid) for q, rid in _own_right(log, all_views[half:], own)]
        per_building.append(right)
        print(
            f"  {log}: {half} rooms, {len(right)} of {len(all_views) - half} views "
            "recognized right by their own building",
            flush=True,
        )
    queries = _spread(per_building, n_queries)
    return Campus(views, models, sources, queries)


def _own_right(
    log: str, queries: list[StationView], own: dict[int, StationView]
) -> list[tuple[StationView, int]]:
    """The queries ``decide`` gets right against their own building alone, with the room.

    Cached in the temp dir under a hash of the log and of the core's source (deciding a few
    hundred views takes minutes on a busy machine): a change of the core decides afresh.
    """
    digest = hashlib.blake2b(digest_size=12)
    digest.update(f"{log} {(DATA / f'{log}-corrected.log.gz').stat().st_size}".encode())
    for src in sorted(Path(roomrec_core.__file__).parent.rglob("*.py")):
        digest.update(src.read_bytes())
    cache = Path(tempfile.gettempdir()) / "roomrec-bench-campus" / f"{digest.hexdigest()}.json"
    if cache.is_file():
        found = json.loads(cache.read_text())
    else:
        models = {rid: RoomModel.from_points(v.points_xy) for rid, v in own.items()}
        found = []
        for n, q in enumerate(queries):
            dec = decide(models, q.points_xy, THRESHOLD)
            if _right(dec, q, own) and dec.room_id is not None:
                found.append([n, dec.room_id])
        cache.parent.mkdir(exist_ok=True)
        cache.write_text(json.dumps(found))
    return [(queries[n], int(rid)) for n, rid in found]


def _spread(per_building: list[list[Query]], n: int) -> list[Query]:
    """About ``n`` queries, as evenly over the buildings as they have them."""
    out: list[Query] = []
    share = math.ceil(n / len(per_building))
    for qs in per_building:
        pick = np.unique(np.linspace(0, len(qs) - 1, min(share, len(qs))).round().astype(int))
        out += [qs[i] for i in pick] if qs else []
    return out[:n]


def distractor(source: StationView, rng: np.random.Generator) -> RoomModel:
    """A real view mirrored, turned, moved, thinned and jittered, as a new room model."""
    pts = source.points_xy * np.array([-1.0, 1.0])
    pts = pts[rng.random(len(pts)) < rng.uniform(0.7, 0.95)]
    pts = pts + rng.normal(scale=0.03, size=pts.shape)
    x, y = rng.uniform(-5.0, 5.0, 2)
    pose = Pose2(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
    return RoomModel.from_points(pose.apply(pts))


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def grow(campus: Campus, n_rooms: int, rng: np.random.Generator) -> float:
    """Add distractors until the campus holds ``n_rooms`` models; returns seconds taken."""
    t0 = time.perf_counter()
    next_id = max(campus.models) + 1
    while len(campus.models) < n_rooms:
        source = campus.sources[int(rng.integers(len(campus.sources)))]
        campus.models[max(next_id, ID_STRIDE * len(LOGS))] = distractor(source, rng)
        next_id = max(next_id, ID_STRIDE * len(LOGS)) + 1
    return time.perf_counter() - t0


def _lost_at(index: RoomIndex, q: Query) -> str:
    """Where a missed query's own-building room fell out: not in stage zero's pool, not
    among the rooms the index hands to the full fit, or kept and still not decided right
    (another room fitted as well or better). The data as ``decide`` sees it (its cells)."""
    cells = occupied_cells(q.view.points_xy, cell_size_m=CELL_SIZE_M)
    if q.room_id not in set(index.descriptor_shortlist(cells).tolist()):
        return "stage zero"
    if q.room_id not in index.rank(cells, keep=DEFAULT_RECOGNITION.prerank_keep):
        return "stages one to three"
    return "the decision"


def run_block(campus: Campus, n_full: int) -> None:
    """Time and score lost-mode ``decide`` over every room of the campus; print one block."""
    models = campus.models
    t0 = time.perf_counter()
    index = index_for(models)
    t_index = time.perf_counter() - t0
    wall, cpu = [], []
    right = kept = 0
    full_right = full_decide_right = 0
    lost_at = {"stage zero": 0, "stages one to three": 0, "the decision": 0}
    for n, q in enumerate(campus.queries):
        ts, tc = time.perf_counter(), time.process_time()
        dec = decide(models, q.view.points_xy, THRESHOLD)
        wall.append(time.perf_counter() - ts)
        cpu.append(time.process_time() - tc)
        ok = _right(dec, q.view, campus.views)
        right += ok
        kept += q.room_id in set(index.descriptor_shortlist(q.view.points_xy).tolist())
        if not ok:
            lost_at[_lost_at(index, q)] += 1
        if n < n_full:
            full = decide(models, q.view.points_xy, THRESHOLD, prerank_keep=len(models))
            full_right += _right(full, q.view, campus.views)
            full_decide_right += ok
    n_q = len(campus.queries)
    ms = 1e3 * np.asarray(wall)
    print(
        f"  decide (lost, keep 8): median {np.median(ms):.0f} ms, p90 "
        f"{np.percentile(ms, 90):.0f} ms wall; median {1e3 * statistics.median(cpu):.0f} ms "
        f"CPU; index update {t_index:.1f} s; {n_q} queries",
        flush=True,
    )
    print(
        f"  recall against own building alone: {right}/{n_q} ({right / max(n_q, 1):.2f}); "
        f"descriptor stage kept the own-building room in {kept}/{n_q}"
    )
    print(
        "  misses, by where the own-building room fell out: "
        + ", ".join(f"{k} {v}" for k, v in lost_at.items())
    )
    if n_full:
        ratio = f"{full_decide_right / full_right:.2f}" if full_right else "n/a"
        print(
            f"  full loop (every model fitted) on {min(n_full, n_q)} queries: {full_right} "
            f"right; decide {full_decide_right}; ratio {ratio}",
            flush=True,
        )


def main() -> None:
    if not DATA.is_dir():
        print(f"  skipped: {DATA} is absent (the four Carmen logs)")
        return
    n_queries = int(os.environ.get("ROOMREC_BENCH_CAMPUS_QUERIES", "40"))
    n_full = int(os.environ.get("ROOMREC_BENCH_CAMPUS_FULL", "8"))
    sizes = [
        int(s) for s in os.environ.get("ROOMREC_BENCH_CAMPUS_SIZES", "1000,10000,100000").split(",")
    ]
    rng = np.random.default_rng(20261218)
    tracemalloc.start()
    rss0 = _rss_bytes()
    campus = load_campus(n_queries)
    made = made_bytes = 0  # distractors made, and the memory they took (traced)
    for n_rooms in sizes:
        before, n_before = tracemalloc.get_traced_memory()[0], len(campus.models)
        seconds = grow(campus, n_rooms, rng)
        made_bytes += tracemalloc.get_traced_memory()[0] - before
        made += len(campus.models) - n_before
        models_bytes = made_bytes / max(made, 1) * len(campus.models)
        cells = np.mean([len(m) for m in campus.models.values()])
        print(
            f"{n_rooms} rooms ({len(campus.views)} real): distractors made in {seconds:.0f} s, "
            f"mean {cells:.0f} cells a model",
            flush=True,
        )
        full = n_full if n_rooms <= 1_000 else (n_full // 4 if n_rooms <= 10_000 else 0)
        run_block(campus, full)
        index = index_for(campus.models)
        print(
            f"  memory: models {models_bytes / 2**20:.0f} MiB "
            f"({models_bytes / len(campus.models) / 1e3:.1f} kB a room, traced), index "
            f"{index.nbytes / 2**20:.0f} MiB by its own count (of which the descriptor graph "
            f"{index.graph_nbytes / 2**20:.0f} MiB); all traced "
            f"{(tracemalloc.get_traced_memory()[0] + index.graph_nbytes) / 2**20:.0f} MiB; "
            f"resident memory grew {(_rss_bytes() - rss0) / 2**20:.0f} MiB",
            flush=True,
        )


if __name__ == "__main__":
    main()
