"""The API's own documentation: the OpenAPI document and Swagger UI (viewer)."""

from __future__ import annotations

import base64
import hashlib
import re
from typing import Any

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse

from service.api.auth import VIEWER

router = APIRouter(tags=["docs"], dependencies=[VIEWER])

SWAGGER_CDN = "https://cdn.jsdelivr.net"
FAVICON_HOST = "https://fastapi.tiangolo.com"


def _inline_script_hashes(html: str) -> str:
    """CSP sources allowing exactly the page's inline scripts."""
    scripts = re.findall(r"<script>(.*?)</script>", html, flags=re.S)
    return " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(s.encode()).digest()).decode() + "'"
        for s in scripts
    )


def swagger_page(title: str) -> HTMLResponse:
    """Swagger UI (loaded from its CDN) with a Content-Security-Policy allowing that and
    nothing else: its scripts and styles from the CDN, its one inline script by hash, the
    OpenAPI document and the requests it tries out from this daemon."""
    page = get_swagger_ui_html(openapi_url="/openapi.json", title=title)
    html = bytes(page.body).decode()
    csp = (
        f"default-src 'none'; script-src {SWAGGER_CDN} {_inline_script_hashes(html)}; "
        f"style-src {SWAGGER_CDN} 'unsafe-inline'; img-src 'self' data: {FAVICON_HOST}; "
        "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    )
    return HTMLResponse(html, headers={"Content-Security-Policy": csp})


@router.get("/openapi.json", include_in_schema=False)
async def openapi_document(request: Request) -> JSONResponse:
    """The OpenAPI document of this daemon."""
    doc: dict[str, Any] = request.app.openapi()
    return JSONResponse(doc)


@router.get("/docs", include_in_schema=False)
async def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI over the OpenAPI document."""
    return swagger_page(f"{request.app.title} - API")
