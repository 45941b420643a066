"""roomrec_client: it covers every operation of openapi.json, its models match the schemas,
and it drives a real app (sync and async), raising typed errors with the server's detail."""

from __future__ import annotations

import asyncio
import inspect
import json
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from pydantic import BaseModel

import roomrec_client
from roomrec_client import (
    ABSENT,
    OPERATIONS,
    AsyncClient,
    Client,
    Forbidden,
    Invalid,
    NotFound,
    ServerUnavailable,
    TooLarge,
    Unauthorized,
    models,
)
from roomrec_client.errors import raise_for_answer
from tests.support import make_client

ROOT = Path(__file__).resolve().parents[2]
OPENAPI = json.loads((ROOT / "openapi.json").read_text())
SCHEMAS: dict[str, Any] = OPENAPI["components"]["schemas"]
EXAMPLES = ROOT / "examples"
ADMIN = "s3cret-admin-token"


def _operation_ids() -> list[str]:
    return [op["operationId"] for ops in OPENAPI["paths"].values() for op in ops.values()]


def test_every_operation_of_openapi_has_a_method_in_both_clients() -> None:
    missing = sorted(set(_operation_ids()) - set(OPERATIONS))
    assert missing == [], f"operations of openapi.json without a client method: {missing}"
    assert set(OPERATIONS) <= set(_operation_ids()), "OPERATIONS names operations not served"
    for method in OPERATIONS.values():
        assert callable(getattr(Client, method)), method
        assert inspect.iscoroutinefunction(getattr(AsyncClient, method)), method


def _nullable(prop: dict[str, Any]) -> bool:
    return any(alt.get("type") == "null" for alt in prop.get("anyOf", []))


def _allows_none(annotation: Any) -> bool:
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        return type(None) in typing.get_args(annotation)
    return annotation is Any


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_each_schema_has_a_model_with_its_fields_and_their_optionality(name: str) -> None:
    cls = getattr(models, name, None)
    assert isinstance(cls, type) and issubclass(cls, BaseModel), f"no model {name}"
    schema = SCHEMAS[name]
    required = set(schema.get("required", []))
    for field, prop in schema.get("properties", {}).items():
        assert field in cls.model_fields, f"{name}.{field} missing from the client's model"
        info = cls.model_fields[field]
        assert info.is_required() == (field in required), f"{name}.{field}: required differs"
        assert _allows_none(info.annotation) == _nullable(prop), f"{name}.{field}: nullability"


@pytest.fixture
def app(tmp_path: Path) -> Iterator[TestClient]:
    """An open daemon (no key, no admin token): every request allowed."""
    with make_client(tmp_path, max_body_bytes=1_000_000) as c:
        yield c


@pytest.fixture
def protected(tmp_path: Path) -> Iterator[tuple[TestClient, str]]:
    """A protected daemon (the admin token set) and a viewer key of it."""
    with make_client(tmp_path, admin_token=ADMIN, key_recheck_s=0) as c:
        store: Any = c.app.state.roomrec.store  # type: ignore[attr-defined]
        yield c, store.create_key("the-viewer", "viewer")[1]


def _scan(name: str) -> dict[str, Any]:
    body: dict[str, Any] = json.loads((EXAMPLES / "curl" / f"{name}.json").read_text())
    return body


def test_the_client_drives_scans_rooms_and_the_map(protected: tuple[TestClient, str]) -> None:
    rr = Client(http=protected[0], api_key=ADMIN)
    first, again = _scan("office-first"), _scan("office-again")
    founded = rr.send_scan("r1", points=first["points"], mode="new_room")
    assert founded.outcome == "new_room" and founded.scan_id is not None
    seen = rr.send_scan("r1", points=again["points"], hint=founded.room_id)
    assert seen.outcome == "recognized" and seen.pose is not None
    assert rr.scan(seen.scan_id or 0).outcome == "recognized"
    room_id = founded.room_id or 0
    assert rr.rename_room(room_id, "office").name == "office"
    assert [r.name for r in rr.rooms().data] == ["office"]
    note = rr.annotate(room_id, "door", 0.2, 1.8, label="to the corridor")
    assert rr.room(room_id).annotations[0].label == "to the corridor"
    rr.delete_annotation(room_id, note.id)
    assert rr.room_image_svg(room_id).startswith("<")
    assert rr.room_image_png(room_id, px_per_m=20).startswith(b"\x89PNG")
    other = rr.send_scan("r2", points=[[1.0, 2.0], [3.0, -1.0], [-2.0, 0.5]], mode="new_room")
    edge = rr.add_edge(room_id, other.room_id or 0)
    assert edge.kind == "door" and len(rr.map().edges) == 1
    rr.delete_edge(edge.id)
    assert rr.robot("r1").room_id == room_id
    assert rr.run_merge_job().ran and rr.run_decay_job().ran
    assert rr.merges().count == 0 and rr.stats().rooms == 2
    assert rr.health().status == "ok" and rr.ready().status == "ready"
    assert "roomrec" in rr.metrics() and "<html" in rr.dashboard().lower()
    rr.delete_room(other.room_id or 0)
    assert rr.rooms().count == 1


def test_the_client_pages_the_scans_and_reads_robots_job_runs_and_history(
    protected: tuple[TestClient, str],
) -> None:
    rr = Client(http=protected[0], api_key=protected[1])  # a viewer reads them all
    robot = Client(http=protected[0], api_key=ADMIN)
    first, again = _scan("office-first"), _scan("office-again")
    founded = robot.send_scan("r1", points=first["points"], mode="new_room")
    sent = [founded.scan_id] + [
        robot.send_scan(r, points=again["points"], hint=founded.room_id).scan_id
        for r in ("r1", "r2", "r1")
    ]
    robot.run_decay_job()
    ids, cursor = [], None
    while True:
        page = rr.scans(limit=2, cursor=cursor)
        ids += [s.id for s in page.data]
        if (cursor := page.next_cursor) is None:
            break
    assert ids == sorted(sent, reverse=True) and page.count == 4
    mine = rr.scans(robot_id="r1", outcome="recognized", since="2000-01-01T00:00:00Z")
    assert [s.id for s in mine.data] == [sent[3], sent[1]]
    assert [r.robot_id for r in rr.robots().data] == ["r1", "r2"]
    assert rr.scan(sent[1] or 0).candidates is not None
    history = rr.room_history(founded.room_id or 0, limit=10)
    assert [v.cause for v in history.data][-1] == "founded" and history.count == len(history.data)
    runs = rr.job_runs(job="decay")
    assert [(r.job, r.status) for r in runs.data] == [("decay", "ok")]


def test_a_lost_robot_sends_hint_null_and_a_tracked_one_none(app: TestClient) -> None:
    rr = Client(http=app)
    pts = _scan("office-first")["points"]
    rr.send_scan("r1", points=pts, mode="new_room")
    lost = rr.send_scan("r1", points=pts, mode="query", hint=None, odometry=(0.0, 0.0, 0.0))
    assert lost.searched == "all"
    tracked = rr.send_scan("r1", points=pts, mode="query", hint=ABSENT)
    assert tracked.searched == "hint"


def test_stereo_goes_up_as_multipart(app: TestClient) -> None:
    meta = json.loads((EXAMPLES / "stereo" / "meta.json").read_text())
    views = [
        (
            v["heading_deg"],
            *((EXAMPLES / "stereo" / f"{v[side]}.png").read_bytes() for side in ("left", "right")),
        )
        for v in meta["views"][:2]
    ]
    rr = Client(http=app)
    try:
        answer = rr.send_stereo("s1", camera=meta["camera"], views=views, mode="new_room")
        assert answer.outcome == "new_room"
    except Invalid as exc:  # two views may hold too few edges: the daemon says so
        assert "feature" in exc.detail or "segment" in exc.detail


def test_4xx_answers_raise_typed_errors_with_the_servers_detail(app: TestClient) -> None:
    with pytest.raises(NotFound) as not_found:
        Client(http=app).room(99)
    assert not_found.value.status_code == 404 and "99" in not_found.value.detail
    with pytest.raises(Invalid):
        Client(http=app).send_scan("r1", points=[[float("1e9"), 0.0]])
    with pytest.raises(TooLarge):
        Client(http=app).send_scan("r1", points=[[0.5, 0.25]] * 100_000)


def test_credentials_missing_wrong_or_short_of_the_role_raise_their_errors(
    protected: tuple[TestClient, str],
) -> None:
    app, viewer = protected
    with pytest.raises(Unauthorized):
        Client(http=app).stats()
    with pytest.raises(Unauthorized):
        Client(http=app, api_key="not-a-key").stats()
    assert Client(http=app, api_key=viewer).stats().rooms == 0
    with pytest.raises(Forbidden) as caught:
        Client(http=app, api_key=viewer).run_merge_job()
    assert caught.value.status_code == 403 and caught.value.detail


def test_503_raises_server_unavailable_with_retry_after() -> None:
    req = httpx.Request("GET", "http://x/v1/rooms")
    answer = httpx.Response(
        503, json={"detail": "the database is locked"}, headers={"Retry-After": "2"}, request=req
    )
    with pytest.raises(ServerUnavailable) as caught:
        raise_for_answer(answer)
    assert caught.value.retry_after == 2.0 and caught.value.detail == "the database is locked"


def test_the_api_key_goes_as_a_bearer_header() -> None:
    seen: list[str | None] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers.get("Authorization"))
        return httpx.Response(200, json={"status": "ok"})

    http = httpx.Client(base_url="http://x", transport=httpx.MockTransport(handler))
    Client(http=http, api_key="k1").health()
    Client(http=http).health()
    assert seen == ["Bearer k1", None]


def test_the_async_client_answers_like_the_sync_one(app: TestClient) -> None:
    pts = _scan("office-first")["points"]

    async def drive() -> tuple[str, int]:
        transport = httpx.ASGITransport(app=app.app)
        async with (
            httpx.AsyncClient(transport=transport, base_url="http://localhost") as http,
            AsyncClient(http=http) as rr,
        ):
            answer = await rr.send_scan("a1", points=pts, mode="new_room")
            with pytest.raises(NotFound):
                await rr.room(12345)
            return answer.outcome, (await rr.rooms()).count

    assert asyncio.run(drive()) == ("new_room", 1)


def test_the_client_imports_neither_the_service_nor_numpy() -> None:
    import ast

    for path in Path(roomrec_client.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else [node.module or ""]
                )
                for n in names:
                    assert n.split(".")[0] not in {
                        "service",
                        "roomrec_core",
                        "roomrec_eval",
                        "numpy",
                    }, f"{path.name} imports {n}"
