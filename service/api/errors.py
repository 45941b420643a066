"""Error answers: always JSON ``{"detail": "..."}`` saying what is wrong and how to fix it.

The handlers of the domain's exceptions (``service.store.errors``) and the error answers
each router documents in the OpenAPI document.
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from sqlalchemy import exc as sa
from starlette.exceptions import HTTPException

from service.api.observe import REQUEST_ID_HEADER, current_request_id
from service.api.schemas import ErrorOut
from service.jobs import JobFailed
from service.store import Conflict, Invalid, NotFound, VersionConflict

log = logging.getLogger("roomrec.errors")

# The default of Retry-After when the app has no settings at hand.
RETRY_AFTER_S = 5

UNAVAILABLE: dict[int | str, dict[str, Any]] = {
    503: {
        "model": ErrorOut,
        "description": "The database is unreachable or full, or the daemon is starting: retry",
        "headers": {
            "Retry-After": {"description": "seconds", "schema": {"type": "integer"}},
        },
    },
}
AUTH_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorOut, "description": "No credential, or not a valid one (protected daemon)"},
    403: {"model": ErrorOut, "description": "The credential's role may not do this"},
}
ERRORS: dict[int | str, dict[str, Any]] = {
    **AUTH_ERRORS,
    404: {"model": ErrorOut, "description": "Unknown id"},
    409: {"model": ErrorOut, "description": "Conflict with what is stored"},
    413: {"model": ErrorOut, "description": "Request body too large"},
    422: {
        "model": ErrorOut,
        "description": "Invalid input (also a body that is not UTF-8 JSON); `detail` says how "
        "to fix it",
    },
    **UNAVAILABLE,
}

JOB_BUSY: dict[int | str, dict[str, Any]] = {
    409: {
        "model": ErrorOut,
        "description": "The job is already running, in this daemon or another on the database "
        "(one run at a time; this run is recorded as `refused`): `detail` names its holder",
    },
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


def retry_after(request: Request) -> int:
    """The app's ``Retry-After`` for 503 answers, seconds."""
    return int(getattr(request.app.state, "retry_after_s", RETRY_AFTER_S))


def unavailable(request: Request, detail: str) -> JSONResponse:
    """503 with ``Retry-After`` and a ``detail``."""
    seconds = retry_after(request)
    return JSONResponse(
        status_code=503,
        content={"detail": f"{detail}; retry in {seconds} s"},
        headers={"Retry-After": str(seconds)},
    )


def _database_error(exc: sa.DBAPIError) -> str:
    """The first line of the driver's message (``database or disk is full``, ``connection
    refused``), at most 200 characters."""
    text = str(exc.orig).strip().splitlines()
    return text[0][:200] if text else type(exc.orig).__name__


def _install_database(app: FastAPI) -> None:
    """The database's errors: unavailable (503) or a value it cannot hold (422)."""

    @app.exception_handler(sa.OperationalError)
    @app.exception_handler(sa.InterfaceError)
    async def _unavailable(request: Request, exc: sa.DBAPIError) -> JSONResponse:
        log.warning("database unavailable on %s: %s", request.url.path, _database_error(exc))
        return unavailable(request, f"the database is unavailable ({_database_error(exc)})")

    @app.exception_handler(sa.TimeoutError)
    async def _busy(request: Request, _: Exception) -> JSONResponse:
        return unavailable(request, "every database connection is busy")

    @app.exception_handler(sa.DataError)
    async def _data(_: Request, exc: sa.DataError) -> JSONResponse:
        return JSONResponse(
            status_code=422,
            content={"detail": f"a value cannot be stored: {_database_error(exc)}; fix it"},
        )

    @app.exception_handler(HTTPException)
    async def _http(request: Request, exc: HTTPException) -> Response:
        # FastAPI answers a body it cannot decode (not UTF-8) 400 with no hint
        if exc.status_code == 400 and isinstance(exc.__cause__, ValueError):
            return JSONResponse(
                status_code=422,
                content={
                    "detail": f"the body cannot be read as JSON ({exc.__cause__}); send UTF-8 "
                    "JSON with the header Content-Type: application/json"
                },
            )
        if exc.status_code == 503:
            return unavailable(request, str(exc.detail))
        return await http_exception_handler(request, exc)


def install(app: FastAPI) -> None:
    """Register the handlers that turn exceptions into JSON answers."""
    _install_database(app)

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
        # Starlette answers this one outside every middleware: the request id goes on here.
        request_id = current_request_id()
        return JSONResponse(
            status_code=500,
            content={"detail": f"internal error ({type(exc).__name__}); see the daemon's log"},
            headers={REQUEST_ID_HEADER: request_id} if request_id else None,
        )
