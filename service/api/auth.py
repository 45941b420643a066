"""Every route's access rule: ``dependencies=[Depends(require("viewer"))]`` and the like.

``require(*roles)`` lets those roles and ``admin`` through; :data:`PUBLIC` declares a route
open to anyone (health). ``tests/service/test_auth.py`` fails for a route that declares
neither. A protected daemon (``service.access``) answers 401 without a valid credential and
403 when the credential's role may not use the route; an open one lets everything through.

The credential is ``Authorization: Bearer <key>``; for GET and HEAD also the cookie
:data:`KEY_COOKIE`, which a browser gets by opening an HTML page with ``?key=<key>``
(``service.api.guards.KeyToCookie``): the dashboard loads its pictures with it and Swagger UI
its OpenAPI document. The cookie is never taken for a request that changes anything, so a
page elsewhere cannot make the browser change the world model (CSRF).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

from service.access import Access
from service.api.deps import StateDep
from service.domain import Role

KEY_COOKIE = "roomrec_key"
SAFE_METHODS = frozenset({"GET", "HEAD"})

bearer = HTTPBearer(
    auto_error=False,
    description="An API key (`roomrec keys create`) or the `ROOMREC_ADMIN_TOKEN`. Needed only "
    "when the daemon is protected (a key exists or an admin token is set).",
)
BearerDep = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


def _unauthorized(detail: str, *, invalid: bool) -> HTTPException:
    challenge = 'Bearer error="invalid_token"' if invalid else "Bearer"
    return HTTPException(401, detail=detail, headers={"WWW-Authenticate": challenge})


def credential(request: Request, header: HTTPAuthorizationCredentials | None) -> str | None:
    """The secret sent with the request: the bearer header, else (GET, HEAD) the cookie."""
    if header is not None and header.credentials:
        return header.credentials
    if request.method in SAFE_METHODS:
        return request.cookies.get(KEY_COOKIE) or None
    return None


async def role_of(access: Access, secret: str) -> Role | None:
    """The secret's role; the database read and the hash check, when needed, off the loop."""
    if access.role_is_known(secret):
        return access.role_of(secret)
    return await run_in_threadpool(access.role_of, secret)


async def is_protected(access: Access) -> bool:
    if access.protected_is_known():
        return access.protected()
    return await run_in_threadpool(access.protected)


class Requirement:
    """A route's access rule (a FastAPI dependency): the roles it lets through besides
    ``admin``."""

    def __init__(self, *roles: Role) -> None:
        self.roles: frozenset[Role] = frozenset(roles) | {"admin"}

    def __repr__(self) -> str:
        return f"require({', '.join(sorted(self.roles))})"

    async def __call__(self, request: Request, state: StateDep, header: BearerDep) -> None:
        if not await is_protected(state.access):
            return
        secret = credential(request, header)
        if secret is None:
            raise _unauthorized(
                "this endpoint needs an API key: send 'Authorization: Bearer <key>' (an HTML "
                "page also takes ?key=<key> once); roomrec keys create makes one",
                invalid=False,
            )
        role = await role_of(state.access, secret)
        if role is None:
            raise _unauthorized("the API key is not valid (unknown or revoked)", invalid=True)
        if role not in self.roles:
            wanted = " or ".join(sorted(self.roles))
            raise HTTPException(403, detail=f"a {role} key may not do this; it needs {wanted}")


class Public:
    """The access rule of a route open to anyone, protected daemon or not (health)."""

    roles: frozenset[Role] = frozenset()

    def __repr__(self) -> str:
        return "public"

    async def __call__(self) -> None:
        return None


def require(*roles: Role) -> Requirement:
    """The rule letting ``roles`` (and ``admin``) use a route: ``require("robot")`` sends
    scans, ``require("robot", "viewer")`` reads the world model, ``require("viewer")``
    reads the rest, ``require("admin")`` changes things by hand."""
    return Requirement(*roles)


PUBLIC = Public()
ROBOT = Depends(require("robot"))
READER = Depends(require("robot", "viewer"))
VIEWER = Depends(require("viewer"))
ADMIN = Depends(require("admin"))
OPEN = Depends(PUBLIC)
