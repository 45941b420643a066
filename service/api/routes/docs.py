"""The API's own documentation: the OpenAPI document and Swagger UI (viewer), whose files
come from this daemon (``/static/``), never from a CDN: ``/docs`` works offline."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse

from service.api.auth import VIEWER
from service.api.pages import environment

router = APIRouter(tags=["docs"], dependencies=[VIEWER])

# Swagger UI sets inline styles from its script and draws its icons from data: URIs; it
# needs nothing else from anywhere but this daemon.
DOCS_CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'none'; "
    "frame-ancestors 'none'"
)


def swagger_page(title: str) -> HTMLResponse:
    """Swagger UI over ``/openapi.json``, its script and style from ``/static/``."""
    html = environment().get_template("docs.html").render(title=title)
    return HTMLResponse(html, headers={"Content-Security-Policy": DOCS_CSP})


@router.get("/openapi.json", include_in_schema=False)
async def openapi_document(request: Request) -> JSONResponse:
    """The OpenAPI document of this daemon."""
    doc: dict[str, Any] = request.app.openapi()
    return JSONResponse(doc)


@router.get("/docs", include_in_schema=False)
async def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI over the OpenAPI document."""
    return swagger_page(f"{request.app.title} - API")
