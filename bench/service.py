"""The daemon under load: ``POST /v1/scans`` (localize, with a hint) over real HTTP.

A real uvicorn daemon (child process, default settings, SQLite on disk in a temp dir) gets
a few simulated rooms connected in a chain, then scans of those rooms from other places,
each with a hint naming its room (so the room and its neighbours are searched). Measured:
latency from one client (p50, p95) and sustained throughput from 4 concurrent clients.
Targets (issue 3): p50 < 30 ms, >= 50 scans/s. The daemon's own per-scan log lines give
the split of the time between storing, recognizing and updating.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from roomrec_core import occupied_cells, sim
from roomrec_eval.launch import daemon_process

SEED = 20260105
N_ROOMS = 5
QUERIES_PER_ROOM = 24
WARMUP = 10
LATENCY_REQUESTS = 150
THROUGHPUT_CLIENTS = 4
THROUGHPUT_REQUESTS = 400
THROUGHPUT_MAX_S = 30.0
TARGET_P50_MS = 30.0
TARGET_SCANS_PER_S = 50.0


@dataclass(frozen=True)
class Query:
    room_id: int
    points: list[list[float]]


def make_rooms(rng: np.random.Generator) -> list[sim.SimRoom]:
    """Office rooms whose scans hold about 120 groundplane points."""
    rooms = []
    for i in range(N_ROOMS):
        w, d = float(rng.uniform(5.0, 7.0)), float(rng.uniform(4.5, 6.0))
        rooms.append(sim.make_room(rng, width_m=w, depth_m=d, n_furniture=2, name=f"bench-{i}"))
    return rooms


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def build_world(
    client: httpx.Client, rooms: list[sim.SimRoom], rng: np.random.Generator
) -> list[int]:
    """Found one daemon room per simulated room and connect them in a chain."""
    ids = []
    for room in rooms:
        pts = sim.scan(room, sim.random_pose_in(room, rng), rng)
        r = client.post(
            "/v1/scans", json={"robot_id": "builder", "mode": "new_room", "points": pts.tolist()}
        )
        r.raise_for_status()
        ids.append(int(r.json()["room_id"]))
    for a, b in zip(ids[:-1], ids[1:], strict=True):
        client.post("/v1/map/edges", json={"a": a, "b": b, "kind": "door"}).raise_for_status()
    return ids


def make_queries(
    rooms: list[sim.SimRoom], room_ids: list[int], rng: np.random.Generator
) -> list[Query]:
    queries = []
    for _ in range(QUERIES_PER_ROOM):
        for room, rid in zip(rooms, room_ids, strict=True):
            pts = sim.scan(room, sim.random_pose_in(room, rng), rng)
            queries.append(Query(rid, pts.tolist()))
    return queries


def post(client: httpx.Client, q: Query, robot_id: str) -> tuple[float, str]:
    """One localize scan; the outcome, or ``conflict`` for a 409 (the robot would resend)."""
    body: dict[str, Any] = {
        "robot_id": robot_id,
        "mode": "localize",
        "hint": {"room_id": q.room_id},
        "points": q.points,
    }
    t = time.perf_counter()
    r = client.post("/v1/scans", json=body)
    dt_ms = (time.perf_counter() - t) * 1000.0
    if r.status_code == 409:
        return dt_ms, "conflict"
    r.raise_for_status()
    return dt_ms, str(r.json()["outcome"])


def latency_run(base_url: str, queries: list[Query]) -> tuple[list[float], dict[str, int]]:
    outcomes: dict[str, int] = {}
    times: list[float] = []
    with httpx.Client(base_url=base_url, timeout=30.0) as client:
        for i in range(WARMUP):
            post(client, queries[i % len(queries)], "bench-warmup")
        for i in range(LATENCY_REQUESTS):
            dt, outcome = post(client, queries[i % len(queries)], "bench-1")
            times.append(dt)
            outcomes[outcome] = outcomes.get(outcome, 0) + 1
    return times, outcomes


def throughput_run(
    base_url: str, queries: list[Query]
) -> tuple[int, float, list[float], dict[str, int]]:
    """4 clients, each on its own connection and robot, until the request budget or time."""
    lock = threading.Lock()
    issued = 0
    times: list[float] = []
    outcomes: dict[str, int] = {}
    errors: list[BaseException] = []
    deadline = time.perf_counter() + THROUGHPUT_MAX_S

    def client_loop(k: int) -> None:
        nonlocal issued
        with httpx.Client(base_url=base_url, timeout=30.0) as client:
            i = k * 7
            while time.perf_counter() < deadline:
                with lock:
                    if issued >= THROUGHPUT_REQUESTS:
                        return
                    issued += 1
                try:
                    dt, outcome = post(client, queries[i % len(queries)], f"bench-{k}")
                except Exception as exc:  # reported after the run
                    errors.append(exc)
                    return
                with lock:
                    times.append(dt)
                    outcomes[outcome] = outcomes.get(outcome, 0) + 1
                i += 1

    threads = [threading.Thread(target=client_loop, args=(k,)) for k in range(THROUGHPUT_CLIENTS)]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    elapsed = time.perf_counter() - t0
    if errors:
        raise RuntimeError(f"a client failed during the throughput run: {errors[0]!r}")
    return len(times), elapsed, times, outcomes


def server_timings(log_path: Path) -> dict[str, list[float]]:
    """The per-scan timings the daemon logged (store_ms, recognize_ms, update_ms, total_ms)."""
    out: dict[str, list[float]] = {}
    for line in log_path.read_text(errors="replace").splitlines():
        start = line.find('{"')
        if start < 0 or '"event": "scan"' not in line:
            continue
        try:
            record: dict[str, Any] = json.loads(line[start:])
        except json.JSONDecodeError:
            continue
        if record.get("mode") != "localize":
            continue
        for key, value in record.items():
            if key.endswith("_ms"):
                out.setdefault(key, []).append(float(value))
    return out


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process (Linux ``/proc``), None elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_ms_per_scan(before: float | None, after: float | None, n: int) -> str:
    if before is None or after is None or n == 0:
        return "n/a"
    return f"{(after - before) * 1000.0 / n:.1f}"


def verdict(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def main() -> None:
    rng = np.random.default_rng(SEED)
    rooms = make_rooms(rng)
    with tempfile.TemporaryDirectory(prefix="roomrec-bench-") as tmp:
        tmp_path = Path(tmp)
        with daemon_process(db_path=tmp_path / "bench.db", log_path=tmp_path / "daemon.log") as d:
            with httpx.Client(base_url=d.base_url, timeout=30.0) as client:
                room_ids = build_world(client, rooms, rng)
            queries = make_queries(rooms, room_ids, rng)
            n_pts = [len(q.points) for q in queries]
            n_cells = [len(occupied_cells(np.asarray(q.points))) for q in queries]
            print(
                f"daemon at {d.base_url}, SQLite on disk, default settings; {len(room_ids)} rooms "
                f"in a chain; scans: median {statistics.median(n_pts):.0f} points "
                f"({statistics.median(n_cells):.0f} cells)",
                flush=True,
            )
            pid = d.process.pid
            cpu0 = cpu_seconds(pid)
            lat, outcomes = latency_run(d.base_url, queries)
            cpu1 = cpu_seconds(pid)
            p50, p95 = percentile(lat, 50), percentile(lat, 95)
            print(
                f"service localize+hint, 1 client, {len(lat)} scans: p50 {p50:.1f} ms, "
                f"p95 {p95:.1f} ms (target p50 < {TARGET_P50_MS:.0f} ms: {verdict(p50 < 30)}); "
                f"outcomes {outcomes}; daemon CPU "
                f"{cpu_ms_per_scan(cpu0, cpu1, len(lat) + WARMUP)} ms/scan",
                flush=True,
            )
            n, elapsed, times, outcomes = throughput_run(d.base_url, queries)
            cpu2 = cpu_seconds(pid)
            rate = n / elapsed
            print(
                f"service localize+hint, {THROUGHPUT_CLIENTS} clients: {n} scans in "
                f"{elapsed:.1f} s = {rate:.1f} scans/s (target >= {TARGET_SCANS_PER_S:.0f}: "
                f"{verdict(rate >= TARGET_SCANS_PER_S)}); latency under load p50 "
                f"{percentile(times, 50):.1f} ms, p95 {percentile(times, 95):.1f} ms; "
                f"outcomes {outcomes}; daemon CPU {cpu_ms_per_scan(cpu1, cpu2, n)} ms/scan",
                flush=True,
            )
            timings = server_timings(d.log_path)
        parts = ", ".join(
            f"{k} {statistics.median(v):.1f}" for k, v in sorted(timings.items()) if v
        )
        print(f"daemon's own per-scan medians (ms, all localize scans): {parts}", flush=True)
        print(f"machine load average (1, 5, 15 min): {os.getloadavg()}", flush=True)


if __name__ == "__main__":
    main()
