"""Access: every route declares its role, and the role matrix over every route holds."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from fastapi import FastAPI, routing
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.auth import Public, Requirement
from service.settings import Settings
from service.store import Store
from tests.support import make_client

ROBOT_OR_VIEWER = {"robot", "viewer"}
# The contract (docs/api.md, "Access"): who, besides admin, may use each route.
EXPECTED_ROLES: dict[tuple[str, str], set[str] | None] = {
    ("POST", "/v1/scans"): {"robot"},
    ("POST", "/v1/scans/stereo"): {"robot"},
    ("GET", "/v1/scans"): ROBOT_OR_VIEWER,
    ("GET", "/v1/scans/{scan_id}"): ROBOT_OR_VIEWER,
    ("GET", "/v1/rooms"): ROBOT_OR_VIEWER,
    ("GET", "/v1/rooms/{room_id}"): ROBOT_OR_VIEWER,
    ("GET", "/v1/rooms/{room_id}/history"): ROBOT_OR_VIEWER,
    ("GET", "/v1/rooms/{room_id}/look-alikes"): ROBOT_OR_VIEWER,
    ("GET", "/v1/rooms/{room_id}/image.svg"): ROBOT_OR_VIEWER,
    ("GET", "/v1/rooms/{room_id}/image.png"): ROBOT_OR_VIEWER,
    ("PATCH", "/v1/rooms/{room_id}"): set(),
    ("DELETE", "/v1/rooms/{room_id}"): set(),
    ("POST", "/v1/rooms/{room_id}/annotations"): set(),
    ("DELETE", "/v1/rooms/{room_id}/annotations/{annotation_id}"): set(),
    ("GET", "/v1/map"): ROBOT_OR_VIEWER,
    ("POST", "/v1/map/edges"): set(),
    ("DELETE", "/v1/map/edges/{edge_id}"): set(),
    ("GET", "/v1/robots"): ROBOT_OR_VIEWER,
    ("GET", "/v1/robots/{robot_id}"): ROBOT_OR_VIEWER,
    ("POST", "/v1/admin/jobs/merge-duplicates"): set(),
    ("POST", "/v1/admin/jobs/decay"): set(),
    ("GET", "/v1/admin/jobs"): {"viewer"},
    ("GET", "/v1/admin/merges"): {"viewer"},
    ("GET", "/v1/admin/stats"): {"viewer"},
    ("GET", "/metrics"): {"viewer"},
    ("GET", "/v1/version"): {"viewer"},
    ("GET", "/dashboard"): {"viewer"},
    ("GET", "/dashboard/rooms/{room_id}"): {"viewer"},
    ("GET", "/dashboard/scans"): {"viewer"},
    ("GET", "/dashboard/scans/{scan_id}"): {"viewer"},
    ("GET", "/dashboard/jobs"): {"viewer"},
    ("GET", "/docs"): {"viewer"},
    ("GET", "/openapi.json"): {"viewer"},
    ("GET", "/healthz"): None,  # public
    ("GET", "/readyz"): None,  # public, like /healthz
    ("GET", "/static/{name}"): None,  # public: the pages' script, style, Swagger UI's files
    ("GET", "/"): None,  # public: a redirect to /dashboard, which asks for the key
}
PATH_VALUES = {
    "scan_id": "1",
    "room_id": "1",
    "robot_id": "r1",
    "annotation_id": "1",
    "edge_id": "1",
    "name": "dashboard.css",
}


def declared_roles(app: FastAPI) -> tuple[dict[tuple[str, str], set[str] | None], list[str]]:
    """``(method, path) -> roles besides admin`` (None: public) of every route, and the
    routes that declare no role (or more than one)."""
    declared: dict[tuple[str, str], set[str] | None] = {}
    undeclared = []
    for route in routing.iter_route_contexts(app.routes):  # included routers, flattened
        if not isinstance(route.original_route, APIRoute):
            undeclared.append(f"{route.path} (not an APIRoute)")
            continue
        rules = [
            d.call for d in route.dependant.dependencies if isinstance(d.call, Requirement | Public)
        ]
        if len(rules) != 1:
            undeclared.append(
                f"{sorted(route.methods or ())} {route.path}: {len(rules)} access rules"
            )
            continue
        rule = rules[0]
        for method in route.methods or ():
            declared[(method, str(route.path))] = (
                None if isinstance(rule, Public) else set(rule.roles) - {"admin"}
            )
    return declared, undeclared


def _app() -> FastAPI:
    return create_app(Settings(db_url="sqlite://", merge_interval_s=0, decay_interval_s=0))


def test_every_route_declares_its_role_as_the_contract_says() -> None:
    declared, undeclared = declared_roles(_app())
    assert undeclared == [], "declare a role: dependencies=[Depends(require(...))] or PUBLIC"
    assert declared == EXPECTED_ROLES


def test_a_route_without_a_role_is_caught() -> None:
    app = _app()

    @app.get("/v1/forgotten")
    def forgotten() -> dict[str, str]:
        return {}

    _, undeclared = declared_roles(app)
    assert undeclared == ["['GET'] /v1/forgotten: 0 access rules"]


def test_the_openapi_document_declares_bearer_on_every_protected_operation() -> None:
    doc = _app().openapi()
    scheme = doc["components"]["securitySchemes"]["HTTPBearer"]
    assert scheme == {"type": "http", "scheme": "bearer", "description": scheme["description"]}
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            protected = EXPECTED_ROLES[(method.upper(), path)] is not None
            assert (op.get("security") == [{"HTTPBearer": []}]) == protected, (method, path)
            assert ("401" in op["responses"]) == protected, (method, path)


@contextmanager
def keyed_client(tmp_path: Path) -> Iterator[tuple[TestClient, dict[str, str]]]:
    """A protected daemon with a key of each role: the client and role -> key."""
    with make_client(tmp_path, key_recheck_s=0) as c:
        store: Store = c.app.state.roomrec.store  # type: ignore[attr-defined]
        keys = {
            role: store.create_key(f"the-{role}", role)[1] for role in ("robot", "viewer", "admin")
        }
        yield c, keys


@pytest.fixture
def keyed(tmp_path: Path) -> Iterator[tuple[TestClient, dict[str, str]]]:
    with keyed_client(tmp_path) as pair:
        yield pair


@pytest.fixture(scope="module")
def matrix(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, dict[str, str]]]:
    """One protected daemon for the whole matrix (its answers past the access check do not
    matter to it)."""
    with keyed_client(tmp_path_factory.mktemp("matrix")) as pair:
        yield pair


def _concrete(path: str) -> str:
    return re.sub(r"\{(\w+)\}", lambda m: PATH_VALUES[m.group(1)], path)


@pytest.mark.parametrize(("method", "path"), sorted(EXPECTED_ROLES))
def test_role_matrix(matrix: tuple[TestClient, dict[str, str]], method: str, path: str) -> None:
    client, keys = matrix
    allowed = EXPECTED_ROLES[(method, path)]
    url = _concrete(path)
    r = client.request(method, url, follow_redirects=False)  # this route's role, not its target's
    if allowed is None:
        assert r.status_code not in (401, 403)
    else:
        assert r.status_code == 401, r.text
        assert r.headers["www-authenticate"] == "Bearer"
    for role, key in keys.items():
        r = client.request(
            method, url, headers={"Authorization": f"Bearer {key}"}, follow_redirects=False
        )
        if allowed is None or role == "admin" or role in allowed:
            assert r.status_code not in (401, 403), (role, r.status_code, r.text)
        else:
            assert r.status_code == 403, (role, r.status_code, r.text)
            assert role in r.json()["detail"]


def test_a_daemon_with_no_key_and_no_token_is_open(client: TestClient) -> None:
    assert client.get("/v1/admin/stats").status_code == 200
    assert client.get("/dashboard").status_code == 200
    assert client.get("/docs").status_code == 200
    assert client.get("/openapi.json").json()["info"]["title"] == "roomrec"


def test_a_revoked_key_answers_401(keyed: tuple[TestClient, dict[str, str]]) -> None:
    client, keys = keyed
    auth = {"Authorization": f"Bearer {keys['robot']}"}
    assert client.get("/v1/rooms", headers=auth).status_code == 200
    client.app.state.roomrec.store.revoke_key("the-robot")  # type: ignore[attr-defined]
    r = client.get("/v1/rooms", headers=auth)
    assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer error=")
    r = client.get("/v1/rooms", headers={"Authorization": "Bearer rr_madeup"})
    assert r.status_code == 401 and "not valid" in r.json()["detail"]


def test_a_key_is_hashed_once_and_its_use_recorded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from service import access

    calls = []
    real = access.secret_matches
    monkeypatch.setattr(access, "secret_matches", lambda s, h: calls.append(1) or real(s, h))
    with make_client(tmp_path, key_recheck_s=0) as c:
        store: Store = c.app.state.roomrec.store  # type: ignore[attr-defined]
        _, key = store.create_key("v", "viewer")
        for _ in range(3):
            assert c.get("/v1/map", headers={"Authorization": f"Bearer {key}"}).status_code == 200
        assert len(calls) == 1
        assert store.list_keys()[0].last_used_at is not None


def test_the_admin_token_is_an_admin_credential_beside_the_keys(tmp_path: Path) -> None:
    with make_client(tmp_path, admin_token="tok", key_recheck_s=0) as c:
        store: Store = c.app.state.roomrec.store  # type: ignore[attr-defined]
        _, viewer = store.create_key("v", "viewer")
        admin = {"Authorization": "Bearer tok"}
        assert c.post("/v1/admin/jobs/decay", headers=admin).status_code == 200
        view = {"Authorization": f"Bearer {viewer}"}
        assert c.post("/v1/admin/jobs/decay", headers=view).status_code == 403
        assert c.get("/v1/admin/stats", headers=view).status_code == 200


def test_html_pages_take_the_key_once_as_a_query_and_then_a_cookie(
    keyed: tuple[TestClient, dict[str, str]],
) -> None:
    client, keys = keyed
    r = client.get(f"/dashboard?key={keys['admin']}&x=1", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/dashboard?x=1"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    assert client.get("/dashboard").status_code == 200
    assert client.get("/docs").status_code == 200
    assert client.get("/openapi.json").status_code == 200  # what Swagger UI fetches
    assert client.get("/dashboard/scans").status_code == 200  # every page of the dashboard
    assert client.get("/v1/rooms/1/image.svg").status_code == 404  # the dashboard's pictures
    # never for a change: another site's page could make the browser send it (CSRF)
    assert client.post("/v1/admin/jobs/decay").status_code == 401
    client.cookies.clear()
    assert client.get("/v1/rooms?key=" + keys["admin"]).status_code == 401  # pages only
