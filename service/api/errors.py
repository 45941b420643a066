"""Error answers: always JSON ``{"detail": "..."}`` saying what is wrong and how to fix it.

The handlers of the domain's exceptions (``service.store.errors``) and the error answers
each router documents in the OpenAPI document.
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from service.api.schemas import ErrorOut
from service.jobs import JobFailed
from service.store import Conflict, Invalid, NotFound, VersionConflict

log = logging.getLogger("roomrec.errors")

ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorOut, "description": "Unknown id"},
    409: {"model": ErrorOut, "description": "Conflict with what is stored"},
    413: {"model": ErrorOut, "description": "Request body too large"},
    422: {"model": ErrorOut, "description": "Invalid input; `detail` says how to fix it"},
}
ADMIN_ERRORS: dict[int | str, dict[str, Any]] = {
    **ERRORS,
    401: {"model": ErrorOut, "description": "Admin token missing"},
    403: {"model": ErrorOut, "description": "Admin token wrong"},
}


def _location(loc: tuple[Any, ...] | list[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:] if parts[0] == "body" else parts
    out = ""
    for p in parts:
        out += f"[{p}]" if p.isdigit() else (f".{p}" if out else p)
    return out or "body"


def validation_detail(errors: list[dict[str, Any]]) -> str:
    """A readable sentence from pydantic's error list."""
    msgs = []
    for err in errors[:5]:
        loc = list(err.get("loc", ()))
        msg = f"{_location(loc)}: {err.get('msg', 'invalid')}"
        if loc == ["body"]:
            msg += " (send a JSON object with the header Content-Type: application/json)"
        msgs.append(msg)
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    return "; ".join(msgs) + more


def _detail_handler(status: int) -> Callable[[Request, Exception], Awaitable[JSONResponse]]:
    """An exception handler answering ``status`` with the exception's text as the detail."""

    async def handle(_: Request, exc: Exception) -> JSONResponse:
        return JSONResponse(status_code=status, content={"detail": str(exc)})

    return handle


def install(app: FastAPI) -> None:
    """Register the handlers that turn exceptions into JSON answers."""

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [
            {"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": e.get("type")}
            for e in exc.errors()
        ]
        return JSONResponse(
            status_code=422, content={"detail": validation_detail(errors), "errors": errors}
        )

    # the domain's errors carry their own detail
    for error, status in ((Invalid, 422), (NotFound, 404), (Conflict, 409), (VersionConflict, 409)):
        app.add_exception_handler(error, _detail_handler(status))

    @app.exception_handler(JobFailed)
    async def _job(_: Request, exc: JobFailed) -> JSONResponse:
        return JSONResponse(
            status_code=500,
            content={"detail": f"{exc}; it was logged and runs again at its next interval"},
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse(
            status_code=500,
            content={"detail": f"internal error ({type(exc).__name__}); see the daemon's log"},
        )
