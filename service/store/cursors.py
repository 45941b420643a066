"""Opaque cursors of the paged lists: keyset pagination, stable under inserts.

A cursor names the list it belongs to and the key of the last item of a page (a scan's id,
a robot's id): the next page starts after it, so rows inserted meanwhile never shift a page
and no row is listed twice. It is URL-safe base64 of that JSON; nothing else reads it.
"""

from __future__ import annotations

import base64
import binascii
import json
from typing import Any

from service.store.errors import Invalid

MAX_CURSOR_CHARS = 400
MAX_KEY = 2**31 - 1  # the largest id a database Integer holds (PostgreSQL's 32 bits)


def encode(kind: str, key: int | str) -> str:
    """The cursor continuing list ``kind`` after the item of ``key``."""
    raw = json.dumps([kind, key], separators=(",", ":")).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_int(kind: str, cursor: str | None) -> int | None:
    """The id a cursor of list ``kind`` continues after (``None``: from the start)."""
    key = _decode(kind, cursor)
    if key is None:
        return None
    if not isinstance(key, int) or isinstance(key, bool) or not 0 <= key <= MAX_KEY:
        raise _invalid(kind)
    return key


def decode_str(kind: str, cursor: str | None) -> str | None:
    """The string key a cursor of list ``kind`` continues after (``None``: from the start)."""
    key = _decode(kind, cursor)
    if key is not None and not (isinstance(key, str) and key):
        raise _invalid(kind)
    return key


def _decode(kind: str, cursor: str | None) -> Any:
    if cursor is None:
        return None
    if len(cursor) > MAX_CURSOR_CHARS:
        raise _invalid(kind)
    try:
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        doc = json.loads(raw)
    except (binascii.Error, ValueError):
        raise _invalid(kind) from None
    if not (isinstance(doc, list) and len(doc) == 2 and doc[0] == kind) or doc[1] is None:
        raise _invalid(kind)
    return doc[1]


def _invalid(kind: str) -> Invalid:
    return Invalid(
        f"cursor is not one of the {kind} list: pass the next_cursor of the previous page "
        "unchanged, or leave cursor out to start from the first page"
    )
