"""The pages' static files, served by the daemon itself (nothing from the internet): the
dashboard's style and script, and Swagger UI's bundle for ``/docs`` (shipped by the
``fastapi-offline`` package).

Open to anyone, like ``/healthz``: they are the same public code on every daemon and hold no
data; the pages that use them need the viewer role.
"""

from __future__ import annotations

import functools
import hashlib
from importlib import resources

from fastapi import APIRouter, HTTPException, Request, Response

from service.api.auth import OPEN

router = APIRouter(tags=["static"], dependencies=[OPEN])

# name -> (package, file inside it, media type)
ASSETS = {
    "dashboard.css": ("service.api", "static/dashboard.css", "text/css; charset=utf-8"),
    "dashboard.js": ("service.api", "static/dashboard.js", "text/javascript; charset=utf-8"),
    "docs.js": ("service.api", "static/docs.js", "text/javascript; charset=utf-8"),
    "swagger-ui.css": ("fastapi_offline", "static/swagger-ui.css", "text/css; charset=utf-8"),
    "swagger-ui-bundle.js": (
        "fastapi_offline",
        "static/swagger-ui-bundle.js",
        "text/javascript; charset=utf-8",
    ),
    "favicon.png": ("fastapi_offline", "static/favicon.png", "image/png"),
}


@functools.cache
def asset(name: str) -> tuple[bytes, str, str]:
    """The file's bytes, media type and ETag (read once: package data does not change)."""
    package, path, media_type = ASSETS[name]
    data = resources.files(package).joinpath(path).read_bytes()
    return data, media_type, '"' + hashlib.sha256(data).hexdigest()[:32] + '"'


@router.get("/static/{name}", include_in_schema=False)
def static_file(name: str, request: Request) -> Response:
    """One of :data:`ASSETS` (404 for any other name)."""
    if name not in ASSETS:
        raise HTTPException(404, detail=f"no static file {name!r}; the files are {sorted(ASSETS)}")
    data, media_type, etag = asset(name)
    headers = {"ETag": etag, "Cache-Control": "public, max-age=3600"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type=media_type, headers=headers)
