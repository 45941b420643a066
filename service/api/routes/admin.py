"""Administration: run the jobs now, read the merge history and the statistics."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from starlette.concurrency import run_in_threadpool

from service.api import convert
from service.api import listings as ls
from service.api import schemas as s
from service.api.auth import ADMIN, VIEWER
from service.api.deps import Cursor, JobsDep, Limit, StoreDep
from service.api.errors import ERRORS, JOB_BUSY

router = APIRouter(prefix="/v1/admin", tags=["admin"], responses=ERRORS)


@router.post("/jobs/merge-duplicates", dependencies=[ADMIN], responses=JOB_BUSY)
async def run_merge_duplicates(jobs: JobsDep) -> s.MergeJobOut:
    """Run the duplicate merge now and answer when it is done."""
    return s.MergeJobOut(**await run_in_threadpool(jobs.merge_duplicates, trigger="admin"))


@router.post("/jobs/decay", dependencies=[ADMIN], responses=JOB_BUSY)
async def run_decay(jobs: JobsDep) -> s.DecayJobOut:
    """Apply time decay and low-weight pruning now."""
    return s.DecayJobOut(**await run_in_threadpool(jobs.decay, trigger="admin"))


@router.get("/jobs", dependencies=[VIEWER])
def list_job_runs(
    store: StoreDep,
    job: Annotated[Literal["merge-duplicates", "decay"] | None, Query()] = None,
    limit: Limit = 50,
    cursor: Cursor = None,
) -> ls.JobRunPage:
    """The recorded runs of the jobs (ok, failed, refused), newest first."""
    page = store.list_job_runs(job, limit, cursor)
    return ls.JobRunPage(
        data=[convert.job_run(r) for r in page.items],
        count=page.count,
        next_cursor=page.next_cursor,
    )


@router.get("/merges", dependencies=[VIEWER])
def list_merges(store: StoreDep) -> s.MergeList:
    """Every merge of duplicate rooms, oldest first; ``transform`` maps absorbed -> survivor."""
    merges = [
        s.MergeOut(
            survivor=m.survivor,
            absorbed=m.absorbed,
            survivor_origin_scan_id=m.survivor_origin_scan_id,
            absorbed_origin_scan_id=m.absorbed_origin_scan_id,
            transform=convert.pose(m.transform),
            at=m.at,
        )
        for m in store.merges()
    ]
    return s.MergeList(data=merges, count=len(merges))


@router.get("/stats", dependencies=[VIEWER])
def get_stats(store: StoreDep) -> s.StatsOut:
    """Counts of rooms, points, scans by outcome, robots, edges, merges; last job runs."""
    return s.StatsOut(**store.stats())
