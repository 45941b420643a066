"""Two daemons (apps) on one database, admin requests and the scheduler at once: a job's runs
never overlap and a run asked for while one runs answers 409 (SQLite file and PostgreSQL)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from datetime import datetime

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from service.api.app import create_app
from service.settings import Settings
from service.store import tables as t
from tests.support import app_engine

pytestmark = pytest.mark.postgres


@pytest.fixture
def two_daemons(db_url: str) -> Iterator[list[TestClient]]:
    settings = Settings(
        db_url=db_url,
        merge_interval_s=0.2,  # the scheduler tries too, in both daemons
        decay_interval_s=0,
        job_step_pause_s=0.3,
    )
    with ExitStack() as stack:
        # a loopback daemon answers loopback Host names only (DNS rebinding)
        clients = [TestClient(create_app(settings), base_url="http://localhost") for _ in "ab"]
        yield [stack.enter_context(client) for client in clients]


def _runs(client: TestClient) -> list[tuple[str, datetime, datetime, str]]:
    """``(status, started_at, finished_at, trigger)`` of every run of the merge job."""
    q = select(t.JobRun.status, t.JobRun.started_at, t.JobRun.finished_at, t.JobRun.trigger)
    with app_engine(client).connect() as conn:
        rows = conn.execute(q.where(t.JobRun.job == "merge-duplicates")).all()
    return [(r[0], r[1], r[2], r[3]) for r in rows]


def test_a_job_runs_alone_across_two_daemons_and_within_each(
    two_daemons: list[TestClient],
) -> None:
    answers: list[tuple[int, str]] = []

    def ask(client: TestClient, times: int = 1) -> None:
        for _ in range(times):
            r = client.post("/v1/admin/jobs/merge-duplicates")
            answers.append((r.status_code, r.json().get("detail", "")))
            time.sleep(0.05)

    threads = [threading.Thread(target=ask, args=(c, 4)) for c in two_daemons for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    # The scheduler may have held the job at every try: one more admin run, once it is free.
    deadline = time.monotonic() + 10
    while 200 not in [code for code, _ in answers]:
        assert {code for code, _ in answers} <= {409}, answers
        assert time.monotonic() < deadline, "the admin request never got a turn"
        ask(two_daemons[0])
    codes = [code for code, _ in answers]
    assert set(codes) == {200, 409}
    busy = [detail for code, detail in answers if code == 409]
    assert all("already running" in d and "held by" in d for d in busy)

    deadline = time.monotonic() + 10
    while not any(run[3] == "schedule" for run in _runs(two_daemons[0])):
        assert time.monotonic() < deadline, "the scheduler never ran the job"
        time.sleep(0.1)
    runs = _runs(two_daemons[0])
    ok = sorted((start, end) for status, start, end, _ in runs if status == "ok")
    assert len(ok) >= codes.count(200)
    for (_, end), (start, _) in zip(ok, ok[1:], strict=False):
        assert end <= start, "two runs of the merge job overlapped"
    refused = [run for run in runs if run[0] == "refused"]
    assert len(refused) >= codes.count(409)
    assert {trigger for _, _, _, trigger in runs} == {"admin", "schedule"}
