"""What an operator sees of each request: its id (asgi-correlation-id) and its HTTP metrics
(prometheus-fastapi-instrumentator, into the app's own registry).

- ``X-Request-ID``: a client's (or a proxy's) id is kept when it is 1 to 128 characters of
  ``A-Z a-z 0-9 . _ : = + / -`` starting with a letter or digit, otherwise a new one (32 hex
  digits) replaces it; either way every answer carries it, and every log line written while
  the request is answered (:mod:`service.logs`).
- ``http_requests_total{handler, method, status}`` (the route's template, e.g.
  ``/v1/rooms/{room_id}``; ``none`` for a path no route serves), ``http_request_duration_seconds
  {handler, method}``, ``http_request_duration_highr_seconds``, request and response sizes.
"""

from __future__ import annotations

import re
from typing import Any

from asgi_correlation_id import CorrelationIdMiddleware, correlation_id
from fastapi import FastAPI
from prometheus_client import CollectorRegistry
from prometheus_fastapi_instrumentator import Instrumentator, routing
from starlette.requests import HTTPConnection

REQUEST_ID_HEADER = "X-Request-ID"
REQUEST_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._:=+/-]{0,127}")
# http_request_duration_seconds{handler, method}: a scan takes about 10 ms, a job minutes.
DURATION_BUCKETS_S = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)
RESPONSE_HEADER: dict[str, Any] = {
    "description": "The request's id: the client's `X-Request-ID` when valid, else a new "
    "one; it is in every log line of the request",
    "required": True,
    "schema": {"type": "string", "pattern": f"^{REQUEST_ID.pattern}$"},
}


def valid_request_id(value: str) -> bool:
    """Whether a client's ``X-Request-ID`` is kept (see the module notes)."""
    return REQUEST_ID.fullmatch(value) is not None


def current_request_id() -> str | None:
    """The id of the request being answered (None outside a request)."""
    return correlation_id.get()


def instrument(app: FastAPI, registry: CollectorRegistry) -> None:
    """Add the HTTP metrics into ``registry`` and, outermost, the request id middleware
    (call last: every other middleware's answer then carries the id)."""
    Instrumentator(
        should_group_status_codes=False,  # 409, 413, 422 and 503 are told apart
        should_group_untemplated=True,  # unknown paths are one handler, "none"
        registry=registry,
    ).instrument(app, latency_lowr_buckets=DURATION_BUCKETS_S)
    app.add_middleware(
        CorrelationIdMiddleware, header_name=REQUEST_ID_HEADER, validator=valid_request_id
    )


def warm_up(app: FastAPI) -> None:
    """Resolve every route once, as the HTTP metrics do for each request: FastAPI builds the
    routes' contexts on first use, for every router at once when the metrics look a path up
    (0.7 s on a loaded machine), which the first request would otherwise wait for."""
    scope = {"type": "http", "path": "/", "method": "GET", "root_path": "", "headers": []}
    routing.get_route_name(HTTPConnection({**scope, "app": app}), should_include_root_path=False)


def document_request_id(doc: dict[str, Any]) -> None:
    """Declare ``X-Request-ID`` (once, in the components) on every response of every
    operation of an OpenAPI ``doc``."""
    components = doc.setdefault("components", {}).setdefault("headers", {})
    components[REQUEST_ID_HEADER] = RESPONSE_HEADER
    ref = {"$ref": f"#/components/headers/{REQUEST_ID_HEADER}"}
    for path_item in doc.get("paths", {}).values():
        for operation in path_item.values():
            if not isinstance(operation, dict):
                continue
            for response in operation.get("responses", {}).values():
                # a new dict: FastAPI may share one among operations (UNAVAILABLE's)
                response["headers"] = {**response.get("headers", {}), REQUEST_ID_HEADER: ref}
