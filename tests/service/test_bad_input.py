"""Every kind of bad input gets a 4xx with a JSON detail and leaves the database unchanged."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from tests.support import app_engine, body, dump, make_client, room_points

GOOD = [[1.0, 2.0], [3.0, 0.5], [4.0, 4.0], [0.5, 3.0]]


@pytest.fixture(scope="module")
def seeded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """One room (id 1) founded by robot r1; small limits so the limit cases are cheap."""
    tmp: Path = tmp_path_factory.mktemp("bad")
    with make_client(tmp, max_body_bytes=200_000, max_points=1000, max_scan_cells=100) as c:
        pts = room_points(np.random.default_rng(1))
        r = c.post("/v1/scans", json=body(pts, mode="new_room"))
        assert r.status_code == 201
        yield c


def _json(payload: Any) -> dict[str, Any]:
    return {"content": json.dumps(payload), "headers": {"content-type": "application/json"}}


def _raw(text: str) -> dict[str, Any]:
    return {"content": text, "headers": {"content-type": "application/json"}}


BAD_SCANS: list[tuple[str, dict[str, Any], int, str]] = [
    ("nan literal", _raw('{"robot_id": "r1", "points": [[NaN, 1.0]]}'), 422, "NaN"),
    ("infinity literal", _raw('{"robot_id": "r1", "points": [[1.0, Infinity]]}'), 422, "NaN"),
    (
        "nan in segments",
        _raw('{"robot_id": "r1", "segments": [[0, 0, 0, 0, 0, NaN]]}'),
        422,
        "NaN",
    ),
    ("point with three numbers", _json(body([[1.0, 2.0, 3.0]])), 422, "[x, y]"),
    ("ragged points", _json(body([[1.0, 2.0], [3.0]])), 422, "points[1]"),
    ("points not a list", _json({"robot_id": "r1", "points": 5}), 422, "points"),
    (
        "segment with five numbers",
        _json({"robot_id": "r1", "segments": [[1, 2, 3, 4, 5]]}),
        422,
        "segments[0]",
    ),
    (
        "both points and segments",
        _json({"robot_id": "r1", "points": GOOD, "segments": [[0, 0, 0, 0, 0, 1]]}),
        422,
        "both",
    ),
    ("neither points nor segments", _json({"robot_id": "r1"}), 422, "neither"),
    ("too many points", _json(body([[0.1, 0.1]] * 1001)), 422, "at most 1000"),
    (
        "too many occupied cells",
        _json(body([[float(i % 15), float(i // 15)] for i in range(150)])),
        422,
        "at most 100",
    ),
    ("coordinate beyond 100 m", _json(body([[1.0, 2.0], [150.0, 0.0]])), 422, "100 m"),
    (
        "segment beyond 100 m",
        _json({"robot_id": "r1", "segments": [[0, 0, 0, 0, 0, 101]]}),
        422,
        "100 m",
    ),
    ("unknown hinted room", _json(body(GOOD, hint={"room_id": 99})), 422, "room 99"),
    (
        "unknown hinted room in extend",
        _json(body(GOOD, mode="extend_room", hint={"room_id": 99})),
        422,
        "room 99",
    ),
    ("extend_room without hint", _json(body(GOOD, mode="extend_room")), 422, "extend_room"),
    (
        "extend_room with null hint",
        _json(body(GOOD, mode="extend_room", hint=None)),
        422,
        "extend_room",
    ),
    ("unknown mode", _json(body(GOOD, mode="teleport")), 422, "mode"),
    ("missing robot", _json({"points": GOOD}), 422, "robot_id"),
    ("empty robot id", _json(body(GOOD, robot_id="")), 422, "robot_id"),
    ("naive timestamp", _json(body(GOOD, taken_at="2026-01-05T08:00:00")), 422, "taken_at"),
    ("bad hint shape", _json(body(GOOD, hint={"room": 1})), 422, "hint"),
    (
        "nan odometry",
        _raw(
            '{"robot_id": "r1", "points": [[1, 2], [3, 4], [5, 1]], '
            '"odometry": {"x": NaN, "y": 0, "theta": 0}}'
        ),
        422,
        "odometry.x",
    ),
    ("odometry without theta", _json(body(GOOD, odometry={"x": 1.0, "y": 0.0})), 422, "theta"),
    ("not json", _raw("{robot_id: r1"), 422, "JSON"),
    ("body over the limit", _json(body([[0.123456789, 0.123456789]] * 9000)), 413, "limit"),
]


@pytest.mark.parametrize(
    ("case", "request_kwargs", "status", "hint"), BAD_SCANS, ids=[c[0] for c in BAD_SCANS]
)
def test_bad_scan_is_refused_with_detail_and_changes_nothing(
    seeded: TestClient, case: str, request_kwargs: dict[str, Any], status: int, hint: str
) -> None:
    before = dump(app_engine(seeded))
    r = seeded.post("/v1/scans", **request_kwargs)
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str) and hint.lower() in detail.lower(), detail
    assert dump(app_engine(seeded)) == before


BAD_OTHER: list[tuple[str, str, str, dict[str, Any] | None, int]] = [
    ("unknown scan", "GET", "/v1/scans/999", None, 404),
    ("unknown room", "GET", "/v1/rooms/999", None, 404),
    ("unknown room image", "GET", "/v1/rooms/999/image.svg", None, 404),
    ("non-integer room id", "GET", "/v1/rooms/abc", None, 422),
    ("unknown robot", "GET", "/v1/robots/nobody", None, 404),
    ("rename unknown room", "PATCH", "/v1/rooms/999", {"name": "x"}, 404),
    ("rename too long", "PATCH", "/v1/rooms/1", {"name": "x" * 300}, 422),
    ("delete unknown room", "DELETE", "/v1/rooms/999", None, 404),
    (
        "annotate unknown room",
        "POST",
        "/v1/rooms/999/annotations",
        {"kind": "door", "label": "", "x": 0, "y": 0},
        404,
    ),
    ("annotation without kind", "POST", "/v1/rooms/1/annotations", {"x": 0, "y": 0}, 422),
    ("delete unknown annotation", "DELETE", "/v1/rooms/1/annotations/5", None, 404),
    ("edge to unknown room", "POST", "/v1/map/edges", {"a": 1, "b": 999, "kind": "door"}, 422),
    ("edge to itself", "POST", "/v1/map/edges", {"a": 1, "b": 1, "kind": "door"}, 422),
    ("delete unknown edge", "DELETE", "/v1/map/edges/999", None, 404),
    ("image scale out of range", "GET", "/v1/rooms/1/image.png?px_per_m=0", None, 422),
]


@pytest.mark.parametrize(
    ("case", "method", "path", "payload", "status"), BAD_OTHER, ids=[c[0] for c in BAD_OTHER]
)
def test_bad_request_elsewhere_is_refused_and_changes_nothing(
    seeded: TestClient,
    case: str,
    method: str,
    path: str,
    payload: dict[str, Any] | None,
    status: int,
) -> None:
    before = dump(app_engine(seeded))
    r = seeded.request(method, path, json=payload)
    assert r.status_code == status, r.text
    assert isinstance(r.json()["detail"], str) and r.json()["detail"]
    assert dump(app_engine(seeded)) == before


def test_nan_annotation_coordinates_are_refused(seeded: TestClient) -> None:
    before = dump(app_engine(seeded))
    r = seeded.post(
        "/v1/rooms/1/annotations",
        **_raw('{"kind": "door", "label": "", "x": NaN, "y": 0}'),
    )
    assert r.status_code == 422
    assert "x" in r.json()["detail"]
    assert dump(app_engine(seeded)) == before


def test_streamed_body_over_the_limit_is_refused_without_content_length(
    seeded: TestClient,
) -> None:
    before = dump(app_engine(seeded))
    chunk = b" " * 50_000

    def stream() -> Iterator[bytes]:
        yield b'{"robot_id": "r1", "points": [[1, 2]]'
        for _ in range(6):
            yield chunk
        yield b"}"

    r = seeded.post("/v1/scans", content=stream(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert "limit" in r.json()["detail"]
    assert dump(app_engine(seeded)) == before


def test_body_that_is_not_a_json_object_says_how_to_send_one(seeded: TestClient) -> None:
    before = dump(app_engine(seeded))
    r = seeded.post(
        "/v1/scans",
        content=b'{"robot_id": "r1", "points": [[1, 2]]}',
        headers={"content-type": "application/x-www-form-urlencoded"},
    )
    assert r.status_code == 422
    assert "Content-Type: application/json" in r.json()["detail"]
    assert dump(app_engine(seeded)) == before
