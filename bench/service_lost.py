"""The daemon in lost mode: real views of one building, no hints, 4 clients.

Run with ``python -m bench service_lost``. A real uvicorn daemon (child process, default
settings, SQLite on disk in a temp dir) founds one room per station view of the first half
of the Intel Research Lab log (views every 2 m, as ``roomrec eval carmen``); then 4 clients,
each on its own connection and robot, send the views of the second half in ``localize`` mode
without a hint, so every scan is decided against every room (the daemon's lost-mode search,
through the index). Measured: sustained scans per second and the latency under that load;
target (issue 10) at least 50 scans/s. Skipped with a message when ``../shared/data/carmen``
is absent.
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

from bench.service import cpu_ms_per_scan, cpu_seconds, percentile, verdict
from roomrec_core.datasets.carmen import load_station_views
from roomrec_eval.launch import daemon_process

LOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "carmen" / "intel-corrected.log.gz"
CLIENTS = 4
WARMUP = 8
REQUESTS = 400
MAX_S = 40.0
TARGET_SCANS_PER_S = 50.0


def post(client: httpx.Client, points: list[list[float]], robot_id: str) -> tuple[float, str]:
    """One localize scan without a hint; its latency (ms) and outcome."""
    body: dict[str, Any] = {"robot_id": robot_id, "mode": "localize", "points": points}
    t = time.perf_counter()
    r = client.post("/v1/scans", json=body)
    dt_ms = (time.perf_counter() - t) * 1000.0
    if r.status_code == 409:
        return dt_ms, "conflict"
    r.raise_for_status()
    return dt_ms, str(r.json()["outcome"])


def run_clients(base_url: str, queries: list[list[list[float]]]) -> tuple[list[float], float, dict]:
    """``CLIENTS`` clients until ``REQUESTS`` scans or ``MAX_S`` seconds."""
    lock = threading.Lock()
    issued = 0
    times: list[float] = []
    outcomes: dict[str, int] = {}
    errors: list[BaseException] = []
    deadline = time.perf_counter() + MAX_S

    def loop(k: int) -> None:
        nonlocal issued
        with httpx.Client(base_url=base_url, timeout=60.0) as client:
            i = k * 11
            while time.perf_counter() < deadline:
                with lock:
                    if issued >= REQUESTS:
                        return
                    issued += 1
                try:
                    dt, outcome = post(client, queries[i % len(queries)], f"lost-{k}")
                except Exception as exc:  # reported after the run
                    errors.append(exc)
                    return
                with lock:
                    times.append(dt)
                    outcomes[outcome] = outcomes.get(outcome, 0) + 1
                i += 1

    threads = [threading.Thread(target=loop, args=(k,)) for k in range(CLIENTS)]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    if errors:
        raise RuntimeError(f"a client failed: {errors[0]!r}")
    return times, time.perf_counter() - t0, outcomes


def main() -> None:
    if not LOG.is_file():
        print(f"  skipped: {LOG} is absent")
        return
    views = load_station_views(LOG)
    half = len(views) // 2
    queries = [v.points_xy.tolist() for v in views[half:]]
    with tempfile.TemporaryDirectory(prefix="roomrec-bench-lost-") as tmp:
        tmp_path = Path(tmp)
        with daemon_process(
            db_path=tmp_path / "bench.db", log_path=tmp_path / "daemon.log", startup_timeout_s=300.0
        ) as d:
            with httpx.Client(base_url=d.base_url, timeout=60.0) as client:
                for v in views[:half]:
                    body = {
                        "robot_id": "builder",
                        "mode": "new_room",
                        "points": v.points_xy.tolist(),
                    }
                    client.post("/v1/scans", json=body).raise_for_status()
                for q in queries[:WARMUP]:
                    post(client, q, "lost-warmup")
            pid = d.process.pid
            cpu0 = cpu_seconds(pid)
            times, elapsed, outcomes = run_clients(d.base_url, queries)
            cpu1 = cpu_seconds(pid)
    rate = len(times) / elapsed
    print(
        f"service localize, no hint, {half} rooms of intel, {CLIENTS} clients: {len(times)} "
        f"scans in {elapsed:.1f} s = {rate:.1f} scans/s (target >= {TARGET_SCANS_PER_S:.0f}: "
        f"{verdict(rate >= TARGET_SCANS_PER_S)}); latency p50 {percentile(times, 50):.0f} ms, "
        f"p95 {percentile(times, 95):.0f} ms; outcomes {outcomes}; daemon CPU "
        f"{cpu_ms_per_scan(cpu0, cpu1, len(times))} ms/scan; load average {os.getloadavg()}",
        flush=True,
    )


if __name__ == "__main__":
    main()
