"""Liveness, readiness, metrics and the build."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST

from service.api import schemas as s
from service.api.auth import OPEN, VIEWER
from service.api.deps import AppState, StateDep
from service.api.errors import AUTH_ERRORS, UNAVAILABLE

router = APIRouter(tags=["system"])

CHECKS = ("migrations", "kernels", "recovery", "database")


@router.get("/healthz", dependencies=[OPEN])
async def healthz() -> s.HealthOut:
    """Liveness: ``ok`` while the process serves (the database is not asked; see
    ``/readyz``)."""
    return s.HealthOut(status="ok")


@router.get("/readyz", dependencies=[OPEN], responses=UNAVAILABLE)
def readyz(request: Request) -> s.ReadyOut:
    """Readiness: 200 when the migrations are applied, every recognition kernel is loaded,
    the scans left pending by a stop are processed and the database takes a write; 503 with
    ``Retry-After`` and what is not ready otherwise."""
    state: AppState | None = getattr(request.app.state, "roomrec", None)
    if state is None:
        raise HTTPException(503, detail="not ready: the daemon is starting or stopping")
    problems = state.readiness.problems()
    if problems:
        raise HTTPException(
            503, detail="not ready: " + "; ".join(f"{k}: {v}" for k, v in problems.items())
        )
    return s.ReadyOut(status="ready", checks=dict.fromkeys(CHECKS, "ok"))


@router.get(
    "/metrics",
    dependencies=[VIEWER],
    response_class=Response,
    responses={
        **AUTH_ERRORS,
        200: {"content": {"text/plain": {}}, "description": "Prometheus text"},
        **UNAVAILABLE,
    },
)
def metrics(state: StateDep) -> Response:
    """Prometheus metrics: HTTP requests, scans by outcome, recognition latency, rooms, job
    runs, the build, the process (the list is in the README, Operations)."""
    return Response(state.metrics.render(), media_type=CONTENT_TYPE_LATEST)


@router.get("/v1/version", dependencies=[VIEWER], responses={**AUTH_ERRORS, **UNAVAILABLE})
async def version(state: StateDep) -> s.VersionOut:
    """What the daemon was built from: version, Python, git commit."""
    b = state.build
    return s.VersionOut(version=b.version, python=b.python, git_sha=b.git_sha)
