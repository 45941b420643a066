"""The daemon's log lines: JSON (python-json-logger) or text, each with the request id, and
no API key in them.

A record's fields are its message and the ``extra`` its caller passed (``event``, ``scan_id``,
``robot_id``, ...); the request id comes from asgi-correlation-id's context (the
``X-Request-ID`` of the request being answered; none outside a request, e.g. a scheduled
job). ``json``: one object a line, ``{"timestamp", "level", "logger", "message",
"request_id", <the extras>}`` (and ``exc_info`` with a traceback). ``text``: ``time level
logger [request id] message {the extras as JSON}``.
"""

from __future__ import annotations

import json
import logging
import re
import sys
from typing import IO, Any, Literal

from asgi_correlation_id import CorrelationIdFilter
from pythonjsonlogger.core import RESERVED_ATTRS
from pythonjsonlogger.json import JsonFormatter

LogFormat = Literal["auto", "json", "text"]

KEY_IN_QUERY = re.compile(r"([?&]key=)[^&\s]*")
# Record attributes that are not a caller's fields: the LogRecord's own, the request id (a
# field of its own), uvicorn's coloured copy of its message, Python 3.12's task name.
NOT_EXTRAS = frozenset(RESERVED_ATTRS) | {"correlation_id", "color_message", "taskName"}
JSON_FIELDS = {
    "levelname": "level",
    "name": "logger",
    "correlation_id": "request_id",
}


class RedactKeys(logging.Filter):
    """Replace ``key=...`` (an API key in a query string) with ``key=***`` in a record's
    message (uvicorn's access log writes the path with its query)."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if "key=" in message:
            record.msg, record.args = KEY_IN_QUERY.sub(r"\1***", message), ()
        return True


def redact_access_log(logger_name: str = "uvicorn.access") -> None:
    """Install :class:`RedactKeys` on the access logger, once (whatever handler it uses)."""
    logger = logging.getLogger(logger_name)
    if not any(isinstance(f, RedactKeys) for f in logger.filters):
        logger.addFilter(RedactKeys())


def extras(record: logging.LogRecord) -> dict[str, Any]:
    """The fields the caller passed as ``extra``."""
    return {k: v for k, v in record.__dict__.items() if k not in NOT_EXTRAS}


class TextFormatter(logging.Formatter):
    """``2026-01-05 08:00:00,123 INFO roomrec.scans [<request id>] scan {"event": ...}``."""

    def formatMessage(self, record: logging.LogRecord) -> str:  # noqa: N802 (logging's name)
        request_id = getattr(record, "correlation_id", None)
        line = f"{self.formatTime(record)} {record.levelname} {record.name} "
        if request_id:
            line += f"[{request_id}] "
        line += record.message
        fields = extras(record)
        if fields:
            line += " " + json.dumps(fields, sort_keys=True, default=str)
        return line


def json_formatter() -> logging.Formatter:
    """One JSON object a line: timestamp (UTC, ISO 8601), level, logger, message,
    request_id, then the record's extras."""
    return JsonFormatter(
        "{levelname}{name}{message}{correlation_id}",
        style="{",
        rename_fields=JSON_FIELDS,
        reserved_attrs=sorted(NOT_EXTRAS),
        timestamp=True,
    )


def resolve(log_format: LogFormat, stream: IO[str]) -> Literal["json", "text"]:
    """``auto``: text on a terminal, JSON otherwise (a container, a file, a pipe)."""
    if log_format != "auto":
        return log_format
    return "text" if stream.isatty() else "json"


class DaemonHandler(logging.StreamHandler):
    """The handler :func:`configure` installs (told apart from others on the root logger)."""


def handler(log_format: LogFormat, stream: IO[str] | None = None) -> logging.Handler:
    """A handler writing ``log_format`` lines to ``stream`` (stderr), with the request id
    and keys redacted in every record it writes."""
    out = stream if stream is not None else sys.stderr
    h = DaemonHandler(out)
    h.setFormatter(json_formatter() if resolve(log_format, out) == "json" else TextFormatter())
    h.addFilter(CorrelationIdFilter())
    h.addFilter(RedactKeys())
    return h


def configure(
    *,
    level: str,
    log_format: LogFormat,
    stream: IO[str] | None = None,
    root: logging.Logger | None = None,
) -> bool:
    """Send every logger's records (the daemon's, uvicorn's) to one :func:`handler` on the
    root logger, at ``level``; True when it did. Like ``logging.basicConfig``, it leaves a
    root logger that another handler writes for alone (an embedding program's, a test
    runner's); a handler an earlier call installed is replaced."""
    root = root if root is not None else logging.getLogger()
    if any(not isinstance(h, DaemonHandler) for h in root.handlers):
        return False
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler(log_format, stream))
    root.setLevel(level.upper())
    return True
