"""A daemon killed or stopped during a merge (a child process, the merge slowed by
``ROOMREC_JOB_STEP_PAUSE_S``): SIGTERM ends it within 5 s, and after SIGKILL the job runs
again within the lease's 30 s of the restart."""

from __future__ import annotations

import json
import signal
import sqlite3
import threading
import time
from pathlib import Path

import httpx
import pytest

from roomrec_eval.launch import daemon_process

pytestmark = pytest.mark.slow
MERGE = "/v1/admin/jobs/merge-duplicates"


def _post_in_background(url: str) -> threading.Thread:
    def post() -> None:
        try:
            httpx.post(url, timeout=60)
        except httpx.HTTPError:
            pass  # the daemon was killed under it

    thread = threading.Thread(target=post, daemon=True)
    thread.start()
    return thread


def _wait_for_the_lease(db_path: Path) -> str:
    """The holder of the merge job's lease, once a run holds it."""
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        with sqlite3.connect(db_path) as conn:
            row = conn.execute(
                "SELECT holder FROM job_leases WHERE name = 'merge-duplicates'"
            ).fetchone()
        if row is not None:
            return str(row[0])
        time.sleep(0.05)
    raise AssertionError("the merge job never started")


def _runs(db_path: Path) -> list[tuple[str, str, dict[str, object]]]:
    with sqlite3.connect(db_path) as conn:
        rows = conn.execute(
            "SELECT status, trigger, detail FROM job_runs WHERE job = 'merge-duplicates' "
            "ORDER BY id"
        ).fetchall()
    return [(status, trigger, json.loads(detail)) for status, trigger, detail in rows]


def test_sigterm_during_a_merge_stops_the_daemon_within_5_s(tmp_path: Path) -> None:
    db_path = tmp_path / "roomrec.db"
    env = {"ROOMREC_JOB_STEP_PAUSE_S": "30", "ROOMREC_MERGE_INTERVAL_S": "0"}
    with daemon_process(db_path=db_path, log_path=tmp_path / "d.log", settings_env=env) as d:
        post = _post_in_background(d.base_url + MERGE)
        _wait_for_the_lease(db_path)
        t0 = time.monotonic()
        d.process.send_signal(signal.SIGTERM)
        d.process.wait(timeout=15)
        stopped_s = time.monotonic() - t0
        post.join(5)
    assert stopped_s < 5.0, f"the daemon took {stopped_s:.1f} s to stop"
    # uvicorn, its shutdown done, ends by raising the signal again (-15)
    assert d.process.returncode in (0, -signal.SIGTERM)
    assert "Application shutdown complete" in d.log_path.read_text()
    print(f"the daemon stopped {stopped_s:.1f} s after SIGTERM")
    ((status, trigger, detail),) = _runs(db_path)
    assert (status, trigger, detail.get("stopped")) == ("ok", "admin", True)


def test_after_sigkill_during_a_merge_the_job_runs_again_within_30_s_of_restart(
    tmp_path: Path,
) -> None:
    db_path = tmp_path / "roomrec.db"
    env = {"ROOMREC_JOB_STEP_PAUSE_S": "30", "ROOMREC_MERGE_INTERVAL_S": "0"}
    with daemon_process(db_path=db_path, log_path=tmp_path / "a.log", settings_env=env) as d:
        _post_in_background(d.base_url + MERGE)
        killed_holder = _wait_for_the_lease(db_path)
        d.process.kill()
        d.process.wait(timeout=15)
    env = {"ROOMREC_MERGE_INTERVAL_S": "0"}
    with daemon_process(db_path=db_path, log_path=tmp_path / "b.log", settings_env=env) as d:
        restarted = time.monotonic()
        while True:
            r = httpx.post(d.base_url + MERGE, timeout=30)
            if r.status_code == 200:
                break
            assert r.status_code == 409 and killed_holder in r.json()["detail"]
            assert time.monotonic() - restarted < 30, "the killed daemon's lease never expired"
            time.sleep(0.5)
        waited_s = time.monotonic() - restarted
    assert r.json()["ran"] is True
    statuses = [status for status, _, _ in _runs(db_path)]
    assert statuses[-1] == "ok" and set(statuses[:-1]) <= {"refused"}
    print(f"the job ran again {waited_s:.1f} s after the restart")
