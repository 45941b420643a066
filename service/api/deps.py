"""The app's state and the dependencies routes ask for."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query, Request
from sqlalchemy import Engine

from service.access import Access
from service.api.schemas import MAX_ID
from service.build import BuildInfo
from service.health import Readiness
from service.jobs import Jobs
from service.metrics import Metrics
from service.pipeline import Pipeline
from service.recovery import Recovery
from service.settings import Settings
from service.store import Store
from service.workers import Workers


@dataclass(eq=False)
class AppState:
    """Everything one running app holds (built in the lifespan, torn down after)."""

    settings: Settings
    build: BuildInfo
    engine: Engine
    store: Store
    workers: Workers
    metrics: Metrics
    pipeline: Pipeline
    jobs: Jobs
    recovery: Recovery
    readiness: Readiness
    access: Access


def get_state(request: Request) -> AppState:
    """The app's state; 503 while it is starting or stopping, or its database is not
    migrated (unreachable since the start)."""
    state: AppState | None = getattr(request.app.state, "roomrec", None)
    if state is None:
        raise HTTPException(503, detail="the daemon is starting or stopping")
    if not state.readiness.migrated:
        raise HTTPException(
            503, detail="the database has been unreachable since the start (not migrated yet)"
        )
    return state


# The dependencies are async (they never block): FastAPI runs a sync dependency in a worker
# thread, a hop per dependency per request.
async def _state(request: Request) -> AppState:
    return get_state(request)


StateDep = Annotated[AppState, Depends(_state)]


async def get_store(state: StateDep) -> Store:
    return state.store


async def get_settings(state: StateDep) -> Settings:
    return state.settings


async def get_pipeline(state: StateDep) -> Pipeline:
    return state.pipeline


async def get_jobs(state: StateDep) -> Jobs:
    return state.jobs


StoreDep = Annotated[Store, Depends(get_store)]
# A path id: bounded by what the database holds (422 beyond, not an overflow in SQL).
IdPath = Annotated[int, Path(ge=1, le=MAX_ID, description="An id, 1 to 2^31 - 1.")]
# A paged list's page size and where it continues (docs/api.md, "Lists").
Limit = Annotated[int, Query(ge=1, le=500, description="Items per page, 1 to 500.")]
Cursor = Annotated[
    str | None,
    Query(
        min_length=1,
        max_length=400,
        description="The next_cursor of the previous page; leave out for the first page.",
    ),
]
SettingsDep = Annotated[Settings, Depends(get_settings)]
PipelineDep = Annotated[Pipeline, Depends(get_pipeline)]
JobsDep = Annotated[Jobs, Depends(get_jobs)]
