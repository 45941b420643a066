"""Liveness and metrics."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Response
from prometheus_client import CONTENT_TYPE_LATEST

from service.api import schemas as s
from service.api.deps import StateDep

router = APIRouter(tags=["system"])


@router.get("/healthz", responses={503: {"model": s.ErrorOut}})
def healthz(state: StateDep) -> s.HealthOut:
    """``ok`` when the daemon and its database answer."""
    try:
        state.store.ping()
    except Exception as exc:
        raise HTTPException(503, detail=f"database does not answer: {type(exc).__name__}") from exc
    return s.HealthOut(status="ok", database="ok")


@router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text"}},
)
def metrics(state: StateDep) -> Response:
    """Prometheus metrics: scans by outcome, recognition latency, rooms, job runs."""
    return Response(state.metrics.render(), media_type=CONTENT_TYPE_LATEST)
