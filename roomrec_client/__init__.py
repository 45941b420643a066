"""roomrec_client: a typed Python client of the roomrec HTTP API (httpx and pydantic only).

>>> from roomrec_client import Client  # doctest: +SKIP
>>> with Client("http://127.0.0.1:8080", api_key=None) as rr:  # doctest: +SKIP
...     answer = rr.send_scan("r1", points=[[1.0, 2.0], [3.0, -1.0], [-2.0, 0.5]])
...     answer.outcome, answer.room_id, answer.pose
"""

from roomrec_client import models
from roomrec_client.async_client import AsyncClient
from roomrec_client.client import Client
from roomrec_client.errors import (
    ApiError,
    Conflict,
    Forbidden,
    Invalid,
    NotFound,
    ServerUnavailable,
    TooLarge,
    Unauthorized,
)
from roomrec_client.operations import ABSENT, OPERATIONS

__all__ = [
    "ABSENT",
    "OPERATIONS",
    "ApiError",
    "AsyncClient",
    "Client",
    "Conflict",
    "Forbidden",
    "Invalid",
    "NotFound",
    "ServerUnavailable",
    "TooLarge",
    "Unauthorized",
    "models",
]
