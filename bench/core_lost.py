"""Lost-mode benchmark: ``decide`` over 1,000 and 10,000 rooms, and its recall.

Run with ``python -m bench core_lost``. Environment: ``ROOMREC_BENCH_QUERIES`` (queries
per block, default 40), ``ROOMREC_BENCH_FULL`` (queries that also run the full loop over
every room: default 20 at 1k, 4 at 10k), ``ROOMREC_BENCH_SIM=0`` to skip the block built
with ``roomrec_core.sim``.

Rooms
-----
Three blocks: 1,000 rooms of the project's simulator (``sim.make_building``, about
10 ms a room), then 1,000 and 10,000 rooms of a lightweight generator here, because
10,000 simulator rooms would take minutes to build. The generator follows the
simulator's statistics: rectangles and Ls of 3.5 to 10 m by 3 to 7 m, corners, door and
window frames, bookcases, wall clutter, free-standing furniture; scans with an 8 m
range, occlusion by the walls, missed features, range-dependent noise, a blind sector
and hallucinated points. Each room model is one scan; each query is a scan of one of
the rooms from another random pose.

What is printed
---------------
* ``decide`` time in lost mode (every room a candidate), median and 90th percentile of
  the wall clock, and the median process CPU time (the machine is shared: wall time
  includes others' load), with the CPU time of ``prerank`` alone. The index is warm
  (the daemon keeps models in memory); its build time is printed apart.
* Index recall: among the queries whose true room the full fit recognizes
  (``match(true model, data)`` reaches the threshold at a pose within 0.5 m / 5 degrees
  of the truth, ``roomrec_eval.truth``), the share whose true room ``prerank`` keeps, at
  1, 4, 8 and 16 kept.
* Recall of ``decide`` (recognized, right room, right pose) over all queries; the same
  for ``decide`` keeping 8 rooms instead of 16 (time and recall); and on
  the first few queries the full loop (``decide`` fitting every room), side by side,
  and their ratio.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from roomrec_core import sim
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.grid import occupied_cells
from roomrec_core.index import prerank
from roomrec_core.model import RoomModel
from roomrec_core.recognize import Decision, decide, match
from roomrec_eval.truth import is_wrong

THRESHOLD = 0.7
KEEP = 8  # decide()'s default prerank_keep


@dataclass(frozen=True)
class FastRoom:
    """A room of the light generator: wall polygon (K, 2) and vertical features (F, 2)."""

    walls_xy: FloatArray
    features_xy: FloatArray


def _wall_points(a: FloatArray, b: FloatArray, t: FloatArray) -> FloatArray:
    return a + t[:, None] * (b - a)


def make_fast_room(rng: np.random.Generator) -> FastRoom:
    """A furnished rectangle or L with the simulator's feature statistics."""
    w, d = rng.uniform(3.5, 10.0), rng.uniform(3.0, 7.0)
    if rng.random() < 0.3:
        nx, ny = w * rng.uniform(0.5, 0.7), d * rng.uniform(0.5, 0.7)
        walls = np.array([[0, 0], [w, 0], [w, ny], [nx, ny], [nx, d], [0, d]], dtype=np.float64)
    else:
        walls = np.array([[0, 0], [w, 0], [w, d], [0, d]], dtype=np.float64)
    feats = [walls]
    starts, ends = walls, np.roll(walls, -1, axis=0)
    lengths = np.hypot(*(ends - starts).T)
    for a, b, length in zip(starts, ends, lengths, strict=True):
        # clutter, then door/window/bookcase pairs of edges along this wall
        n = rng.poisson(2.0 * length)
        feats.append(_wall_points(a, b, rng.uniform(0.05, 0.95, n)))
        for width_m in (0.9, 1.2, 1.0):
            if rng.random() < 0.35 and length > width_m + 0.6:
                t0 = rng.uniform(0.3, length - width_m - 0.3) / length
                feats.append(_wall_points(a, b, np.array([t0, t0 + width_m / length])))
    lo, hi = walls.min(axis=0) + 0.8, walls.max(axis=0) - 0.8
    for _ in range(int(rng.integers(1, 5))):
        c = rng.uniform(lo, np.maximum(hi, lo + 0.1))
        size = rng.uniform([0.5, 0.4], [1.6, 0.9])
        th = rng.uniform(0, math.pi)
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * size / 2
        feats.append(c + box @ rot.T)
    return FastRoom(walls, np.concatenate(feats))


def _inside(walls: FloatArray, p: FloatArray) -> bool:
    x, y = p
    a, b = walls, np.roll(walls, -1, axis=0)
    cross = (a[:, 1] > y) != (b[:, 1] > y)
    xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / np.where(cross, b[:, 1] - a[:, 1], 1.0)
    return bool(np.count_nonzero(cross & (xs > x)) % 2)


def random_fast_pose(room: FastRoom, rng: np.random.Generator) -> Pose2:
    """A pose (room_from_scan) inside the walls, 0.5 m clear of them."""
    lo, hi = room.walls_xy.min(axis=0) + 0.5, room.walls_xy.max(axis=0) - 0.5
    shrunk = room.walls_xy.copy()
    for _ in range(1000):
        p = rng.uniform(lo, hi)
        if _inside(shrunk, p) and _inside(shrunk, p + 0.5) and _inside(shrunk, p - 0.5):
            return Pose2(float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi)))
    raise ValueError("no free pose found; the room is too small")


def fast_scan(
    room: FastRoom, room_from_scan: Pose2, rng: np.random.Generator, *, max_range_m: float = 8.0
) -> FloatArray:
    """Occupied cells (N, 2) of a 360-degree scan, in the scan frame."""
    origin = np.array([room_from_scan.x, room_from_scan.y])
    f = room.features_xy
    rel = f - origin
    r = np.hypot(rel[:, 0], rel[:, 1])
    keep = (r < max_range_m) & (rng.random(len(f)) > 0.1)
    # occlusion by walls: the sight line crosses a wall edge strictly before the feature
    a, b = room.walls_xy, np.roll(room.walls_xy, -1, axis=0)
    e = b - a
    den = rel[:, None, 0] * e[None, :, 1] - rel[:, None, 1] * e[None, :, 0]
    ao = a[None, :, :] - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (ao[..., 0] * e[None, :, 1] - ao[..., 1] * e[None, :, 0]) / den
        u = (ao[..., 0] * rel[:, None, 1] - ao[..., 1] * rel[:, None, 0]) / den
    keep &= ~np.any((s > 0.02) & (s < 0.97) & (u > 0.01) & (u < 0.99), axis=1)
    bearing = np.arctan2(rel[:, 1], rel[:, 0])
    if rng.random() < 0.5:
        blind = rng.uniform(-math.pi, math.pi)
        keep &= np.abs(np.angle(np.exp(1j * (bearing - blind)))) > math.radians(15)
    pts = f[keep] + rng.normal(size=(int(keep.sum()), 2)) * (0.01 + 0.005 * r[keep])[:, None]
    n_fake = rng.poisson(2.0)
    fake = origin + rng.uniform(-max_range_m, max_range_m, (n_fake, 2)) * 0.6
    scan_xy = room_from_scan.inverse().apply(np.concatenate([pts, fake]))
    return occupied_cells(scan_xy)


def _right(dec: Decision, room_id: int, truth: Pose2) -> bool:
    if dec.outcome != "recognized" or dec.room_id != room_id or dec.match is None:
        return False
    return not is_wrong(dec.match.pose, truth)


@dataclass(frozen=True)
class World:
    """How a benchmark makes rooms, poses in them and scans (occupied cells, scan frame)."""

    name: str
    make_rooms: Callable[[np.random.Generator, int], list[Any]]
    random_pose: Callable[[Any, np.random.Generator], Pose2]
    scan_cells: Callable[[Any, Pose2, np.random.Generator], FloatArray]


FAST = World(
    "light generator",
    lambda rng, n: [make_fast_room(rng) for _ in range(n)],
    random_fast_pose,
    fast_scan,
)
SIM = World(
    "roomrec_core.sim",
    sim.make_building,
    sim.random_pose_in,
    lambda room, pose, rng: occupied_cells(sim.scan(room, pose, rng)),
)


def _build(
    world: World, n_rooms: int, rng: np.random.Generator
) -> tuple[list[Any], dict[int, RoomModel], dict[int, Pose2]]:
    rooms = world.make_rooms(rng, n_rooms)
    models: dict[int, RoomModel] = {}
    poses: dict[int, Pose2] = {}
    for i, room in enumerate(rooms):
        pose = world.random_pose(room, rng)
        models[i] = RoomModel.from_points(world.scan_cells(room, pose, rng))
        poses[i] = pose
    return rooms, models, poses


def run(world: World, n_rooms: int, n_queries: int, n_full: int, rng: np.random.Generator) -> None:
    """Benchmark lost-mode ``decide`` over ``n_rooms`` rooms and print one block."""
    t0 = time.perf_counter()
    rooms, models, poses = _build(world, n_rooms, rng)
    t1 = time.perf_counter()
    prerank(models, np.zeros((3, 2)), keep=KEEP)  # warm the index
    t2 = time.perf_counter()
    print(
        f"{n_rooms} rooms ({world.name}): built in {t1 - t0:.1f} s "
        f"(mean {np.mean([len(m) for m in models.values()]):.0f} cells a model), "
        f"index {t2 - t1:.1f} s",
        flush=True,
    )
    wall, cpu, prerank_cpu, wall_wide = [], [], [], []
    decide_wide_ok = 0
    truth_rank: list[int] = []
    decide_ok = full_ok = full_decide_ok = full_n = 0
    for q in range(n_queries):
        rid = int(rng.integers(n_rooms))
        pose = world.random_pose(rooms[rid], rng)
        data = world.scan_cells(rooms[rid], pose, rng)
        model_from_data = poses[rid].inverse() @ pose
        ts, tc = time.perf_counter(), time.process_time()
        dec = decide(models, data, THRESHOLD)
        wall.append(time.perf_counter() - ts)
        cpu.append(time.process_time() - tc)
        decide_ok += _right(dec, rid, model_from_data)
        ts = time.perf_counter()
        dec_wide = decide(models, data, THRESHOLD, prerank_keep=2 * KEEP)
        wall_wide.append(time.perf_counter() - ts)
        decide_wide_ok += _right(dec_wide, rid, model_from_data)
        tc = time.process_time()
        kept = prerank(models, data, keep=2 * KEEP)
        prerank_cpu.append(time.process_time() - tc)
        m = match(models[rid], data)
        if (
            m is not None
            and m.matched_fraction >= THRESHOLD
            and not is_wrong(m.pose, model_from_data)
        ):
            truth_rank.append(kept.index(rid) if rid in kept else 2 * KEEP)
        if q < n_full:
            full = decide(models, data, THRESHOLD, prerank_keep=len(models))
            full_n += 1
            full_ok += _right(full, rid, model_from_data)
            full_decide_ok += _right(dec, rid, model_from_data)
    ms = 1e3 * np.asarray(wall)
    print(
        f"  decide (lost, keep {KEEP}): median {np.median(ms):.1f} ms, "
        f"p90 {np.percentile(ms, 90):.1f} ms wall; median {1e3 * statistics.median(cpu):.1f} ms "
        f"CPU, of which prerank {1e3 * statistics.median(prerank_cpu):.1f} ms; "
        f"{n_queries} queries"
    )
    ranks = np.asarray(truth_rank)
    levels = (1, 4, KEEP, 2 * KEEP)
    at = ", ".join(f"@{k} {np.mean(ranks < k):.1%}" for k in levels) if len(ranks) else ""
    print(
        f"  index recall: true room kept in {np.sum(ranks < KEEP)}/{len(ranks)} queries whose "
        f"true room the full fit recognizes ({at})"
    )
    print(f"  decide recall (right room and pose): {decide_ok}/{n_queries}")
    print(
        f"  decide keeping {2 * KEEP}: median {1e3 * np.median(wall_wide):.1f} ms wall, "
        f"recall {decide_wide_ok}/{n_queries}"
    )
    if full_n:
        ratio = f"{full_decide_ok / full_ok:.2f}" if full_ok else "n/a (full loop recognized none)"
        print(
            f"  full loop (every room fitted) on {full_n} queries: {full_ok}/{full_n} right; "
            f"decide on the same queries {full_decide_ok}/{full_n}; ratio {ratio}",
            flush=True,
        )


def main() -> None:
    rng = np.random.default_rng(20261213)
    n_queries = int(os.environ.get("ROOMREC_BENCH_QUERIES", "40"))
    n_full = int(os.environ.get("ROOMREC_BENCH_FULL", "20"))
    if os.environ.get("ROOMREC_BENCH_SIM", "1") != "0":
        run(SIM, 1_000, n_queries, n_full, rng)
    run(FAST, 1_000, n_queries, n_full, rng)
    run(FAST, 10_000, n_queries, max(1, n_full // 5), rng)


if __name__ == "__main__":
    main()
