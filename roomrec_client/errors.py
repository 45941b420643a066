"""The errors the client raises for the daemon's 4xx and 503 answers, each with its ``detail``."""

from __future__ import annotations

import httpx


class ApiError(Exception):
    """An answer of the daemon that is not a success.

    Attributes
    ----------
    status_code : int
        The HTTP status.
    detail : str
        The daemon's ``detail``: what is wrong and how to fix it.
    """

    status_code: int = 0

    def __init__(self, status_code: int, detail: str) -> None:
        super().__init__(f"{status_code}: {detail}")
        self.status_code = status_code
        self.detail = detail


class Unauthorized(ApiError):
    """401: credentials are missing (pass ``api_key``)."""


class Forbidden(ApiError):
    """403: the credentials are wrong or do not allow this."""


class NotFound(ApiError):
    """404: an unknown id."""


class Conflict(ApiError):
    """409: the request conflicts with the stored state."""


class TooLarge(ApiError):
    """413: the body is larger than the daemon takes."""


class Invalid(ApiError):
    """422: invalid input; ``detail`` says what to fix."""


class ServerUnavailable(ApiError):
    """503: the database is unreachable, full or locked, or the daemon is starting.

    Attributes
    ----------
    retry_after : float or None
        Seconds to wait before trying again (the ``Retry-After`` header), when given.
    """

    def __init__(self, status_code: int, detail: str, retry_after: float | None) -> None:
        super().__init__(status_code, detail)
        self.retry_after = retry_after


ERRORS: dict[int, type[ApiError]] = {
    401: Unauthorized,
    403: Forbidden,
    404: NotFound,
    409: Conflict,
    413: TooLarge,
    422: Invalid,
}


def _detail(response: httpx.Response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text
    detail = body.get("detail") if isinstance(body, dict) else None
    return detail if isinstance(detail, str) else str(detail if detail is not None else body)


def raise_for_answer(response: httpx.Response) -> None:
    """Raise the :class:`ApiError` for a 4xx or 5xx answer; nothing for a success."""
    code = response.status_code
    if code < 400:
        return
    detail = _detail(response)
    if code == 503:
        header = response.headers.get("Retry-After")
        try:
            retry_after = float(header) if header is not None else None
        except ValueError:
            retry_after = None
        raise ServerUnavailable(code, detail, retry_after)
    raise ERRORS.get(code, ApiError)(code, detail)
