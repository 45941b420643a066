"""The jobs page: every recorded run of a job (newest first) with its duration and result."""

from __future__ import annotations

from service.store import JobRunRecord, Page, Store

RUNS_SHOWN = 50


def job_runs(store: Store, *, job: str | None, cursor: str | None) -> Page[JobRunRecord]:
    """One page of job runs (every job's when ``job`` is None)."""
    return store.list_job_runs(job, limit=RUNS_SHOWN, cursor=cursor)
