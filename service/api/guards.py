"""ASGI guards round the app: the Host check, the security headers, ``?key=`` to a cookie
(the access log's redaction of keys is in :mod:`service.logs`).

- :class:`HostCheck`: a daemon on loopback answers only requests addressed to a loopback name
  (400 otherwise), so a web page whose DNS name was rebound to 127.0.0.1 cannot talk to it.
- :class:`SecurityHeaders`: ``X-Content-Type-Options: nosniff`` and ``Referrer-Policy:
  no-referrer`` on every answer, and a strict Content-Security-Policy on every HTML answer
  that sets none itself (``/docs`` sets its own, which lets Swagger UI load from its CDN).
- :class:`KeyToCookie`: ``GET /dashboard?key=<key>`` (or ``/docs``) answers 303 to the same
  page without the key, setting the HttpOnly, SameSite=Strict cookie ``roomrec_key``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from urllib.parse import parse_qsl, urlencode

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.auth import KEY_COOKIE

STRICT_CSP = (
    "default-src 'none'; img-src 'self'; style-src 'self'; base-uri 'none'; "
    "form-action 'none'; frame-ancestors 'none'"
)
COOKIE_SAFE = re.compile(r"[A-Za-z0-9._~+/=-]{1,512}")


async def _answer(
    send: Send, status: int, body: bytes, headers: Iterable[tuple[bytes, bytes]]
) -> None:
    await send({"type": "http.response.start", "status": status, "headers": list(headers)})
    await send({"type": "http.response.body", "body": body})


def host_name(host_header: str) -> str:
    """The name of a Host header without its port: ``[::1]:8080`` -> ``::1``."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1:].partition("]")[0]
    return host.rpartition(":")[0] if host.count(":") == 1 else host


class HostCheck:
    """Answer 400 to requests whose Host is not one of ``allowed`` (with any port)."""

    def __init__(self, app: ASGIApp, *, allowed: Iterable[str]) -> None:
        self.app = app
        self.allowed = frozenset(h.lower() for h in allowed)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            headers = dict(scope.get("headers") or [])
            host = host_name(headers.get(b"host", b"").decode("latin-1"))
            if host not in self.allowed:
                detail = (
                    f"Host {host or '(none)'!r} is not served: this daemon listens on loopback "
                    f"and answers only {', '.join(sorted(self.allowed))} (add a name to "
                    "ROOMREC_ALLOWED_HOSTS for a proxy on this machine)"
                )
                body = json.dumps({"detail": detail}).encode()
                await _answer(send, 400, body, [(b"content-type", b"application/json")])
                return
        await self.app(scope, receive, send)


class SecurityHeaders:
    """Add nosniff and no-referrer to every answer, and :data:`STRICT_CSP` to HTML answers
    that carry no Content-Security-Policy of their own."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers") or [])
                names = {k.lower() for k, _ in headers}
                headers.append((b"x-content-type-options", b"nosniff"))
                headers.append((b"referrer-policy", b"no-referrer"))
                content_type = dict(headers).get(b"content-type", b"")
                if content_type.startswith(b"text/html") and (
                    b"content-security-policy" not in names
                ):
                    headers.append((b"content-security-policy", STRICT_CSP.encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class KeyToCookie:
    """On ``pages``, turn a ``?key=`` query parameter into the key cookie and a redirect to
    the page without it (the key leaves the address bar and the browser's history)."""

    def __init__(self, app: ASGIApp, *, pages: Iterable[str]) -> None:
        self.app = app
        self.pages = frozenset(pages)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] not in self.pages:
            await self.app(scope, receive, send)
            return
        query = parse_qsl(scope.get("query_string", b"").decode("latin-1"))
        keys = [v for k, v in query if k == "key"]
        if scope["method"] != "GET" or not keys:
            await self.app(scope, receive, send)
            return
        rest = urlencode([(k, v) for k, v in query if k != "key"])
        location = scope["path"] + (f"?{rest}" if rest else "")
        headers = [(b"location", location.encode()), (b"cache-control", b"no-store")]
        if COOKIE_SAFE.fullmatch(keys[-1]):
            secure = "; Secure" if scope.get("scheme") == "https" else ""
            cookie = f"{KEY_COOKIE}={keys[-1]}; Path=/; HttpOnly; SameSite=Strict{secure}"
            headers.append((b"set-cookie", cookie.encode()))
        await _answer(send, 303, b"", headers)
