"""The error answers each router documents in the OpenAPI document."""

from __future__ import annotations

from typing import Any

from service.schemas import ErrorOut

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
