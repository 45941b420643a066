"""The daemon tracking robots: ``POST /v1/scans`` with no hint, over real HTTP.

Robots walk the committed real log (``examples/intel-corrected.log.gz``, station views
every 2 m) and send each view as a tracked ``localize`` scan with its odometry (simulated
from the corrected poses with the replay's noise), as a robot living in the building would:
every scan is tracked from the robot's hypotheses, merged when recognized, founds a linked
room when nothing explains it. Measured: latency of one robot walking the whole log (p50,
p95), and throughput of 4 robots walking their own quarter of the log at once (each after
the first robot has built the map). Targets (issue 9): p50 < 30 ms, >= 50 scans/s.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from bench.service import cpu_ms_per_scan, cpu_seconds
from roomrec_core.datasets.carmen import StationView, load_station_views
from roomrec_eval.launch import daemon_process
from roomrec_eval.replay import simulated_odometry

LOG = Path(__file__).resolve().parents[1] / "examples" / "intel-corrected.log.gz"
CLIENTS = 4
TARGET_P50_MS = 30.0
TARGET_SCANS_PER_S = 50.0


def walk(
    client: httpx.Client, views: list[StationView], robot: str, rng: np.random.Generator
) -> tuple[list[float], dict[str, int]]:
    """Send ``views`` in order as robot ``robot``'s tracked scans: latencies (ms), outcomes."""
    times: list[float] = []
    outcomes: dict[str, int] = {}
    for k, view in enumerate(views):
        body: dict[str, Any] = {"robot_id": robot, "points": view.points_xy.tolist()}
        if k > 0:
            body["odometry"] = simulated_odometry(views[k - 1], view, rng, 0.05, 0.0175)
        t = time.perf_counter()
        r = client.post("/v1/scans", json=body)
        times.append((time.perf_counter() - t) * 1000.0)
        r.raise_for_status()
        outcome = r.json()["outcome"]
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    return times, outcomes


def main() -> None:
    views = load_station_views(LOG)
    with tempfile.TemporaryDirectory(prefix="roomrec-bench-") as tmp:
        work = Path(tmp)
        with daemon_process(db_path=work / "bench.db", log_path=work / "daemon.log") as d:
            pid = d.process.pid
            with httpx.Client(base_url=d.base_url, timeout=60.0) as client:
                cpu0 = cpu_seconds(pid)
                lat, outcomes = walk(client, views, "walker", np.random.default_rng(0))
                cpu1 = cpu_seconds(pid)
            p50, p95 = float(np.percentile(lat, 50)), float(np.percentile(lat, 95))
            ok = "met" if p50 < TARGET_P50_MS else "NOT MET"
            print(
                f"tracking, 1 robot walking {LOG.name} ({len(views)} views, odometry): "
                f"p50 {p50:.1f} ms, p95 {p95:.1f} ms (target p50 < {TARGET_P50_MS:.0f} ms: "
                f"{ok}); outcomes {outcomes}; daemon CPU {cpu_ms_per_scan(cpu0, cpu1, len(lat))} "
                f"ms/scan; load average {os.getloadavg()[0]:.1f}",
                flush=True,
            )
            quarters = np.array_split(np.arange(len(views)), CLIENTS)
            results: list[tuple[list[float], dict[str, int]]] = []
            lock = threading.Lock()

            def robot(k: int) -> None:
                with httpx.Client(base_url=d.base_url, timeout=60.0) as c:
                    part = [views[i] for i in quarters[k]]
                    out = walk(c, part, f"robot-{k}", np.random.default_rng(k + 1))
                with lock:
                    results.append(out)

            threads = [threading.Thread(target=robot, args=(k,)) for k in range(CLIENTS)]
            t0 = time.perf_counter()
            cpu2 = cpu_seconds(pid)
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            elapsed = time.perf_counter() - t0
            cpu3 = cpu_seconds(pid)
            if len(results) < CLIENTS:
                lines = d.log_path.read_text(errors="replace").splitlines()
                tail = [x for x in lines if "ERROR" in x or "Error" in x or "line" in x][-30:]
                raise RuntimeError("a robot failed; the daemon's log:\n" + "\n".join(tail))
            n = sum(len(t) for t, _ in results)
            rate = n / elapsed
            under_load = [x for t, _ in results for x in t]
            ok = "met" if rate >= TARGET_SCANS_PER_S else "NOT MET"
            print(
                f"tracking, {CLIENTS} robots at once: {n} scans in {elapsed:.1f} s = "
                f"{rate:.1f} scans/s (target >= {TARGET_SCANS_PER_S:.0f}: {ok}); latency "
                f"under load p50 {statistics.median(under_load):.1f} ms; daemon CPU "
                f"{cpu_ms_per_scan(cpu2, cpu3, n)} ms/scan; load average {os.getloadavg()[0]:.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
