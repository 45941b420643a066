"""Bounded work per request and no 500 from ordinary mistakes: ids beyond what the database
holds, far coordinates and odometry, robot clocks that are off, bodies that are not UTF-8,
image bombs and huge pictures. Each is a 4xx with a detail, nothing stored."""

from __future__ import annotations

import json
import time
import tracemalloc
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from tests.support import app_engine, body, dump, make_client, room_points

BIG_IDS = [2**31, 2**63, 2**64 + 5]
CAMERA = {"fx": 200.0, "fy": 200.0, "cx": 160.0, "cy": 120.0, "baseline_m": 0.15, "height_m": 1.2}


@pytest.fixture
def seeded(tmp_path: Path, db_url: str) -> Iterator[TestClient]:
    """One room (id 1) founded by r1, on SQLite and (with ROOMREC_TEST_PG_URL) PostgreSQL."""
    with make_client(tmp_path, db_url=db_url) as c:
        r = c.post("/v1/scans", json=body(room_points(np.random.default_rng(1)), mode="new_room"))
        assert r.status_code == 201, r.text
        yield c


def _refused(client: TestClient, method: str, path: str, status: int, **kw: Any) -> str:
    before = dump(app_engine(client))
    r = client.request(method, path, **kw)
    assert r.status_code == status, (method, path, r.text)
    detail = r.json()["detail"]
    assert isinstance(detail, str) and detail
    assert dump(app_engine(client)) == before
    return detail


ID_ROUTES = [
    ("GET", "/v1/scans/{}"),
    ("GET", "/v1/rooms/{}"),
    ("PATCH", "/v1/rooms/{}"),
    ("DELETE", "/v1/rooms/{}"),
    ("GET", "/v1/rooms/{}/image.svg"),
    ("GET", "/v1/rooms/{}/image.png"),
    ("POST", "/v1/rooms/{}/annotations"),
    ("DELETE", "/v1/rooms/1/annotations/{}"),
    ("DELETE", "/v1/map/edges/{}"),
]
PAYLOADS = {"PATCH": {"name": "x"}, "POST": {"kind": "door", "x": 0, "y": 0}}


@pytest.mark.parametrize(("method", "path"), ID_ROUTES)
def test_ids_beyond_the_database_are_422_and_the_largest_is_404(
    seeded: TestClient, method: str, path: str
) -> None:
    payload = PAYLOADS.get(method)
    for big in BIG_IDS:
        detail = _refused(seeded, method, path.format(big), 422, json=payload)
        assert "2147483647" in detail
    _refused(seeded, method, path.format(2**31 - 1), 404, json=payload)
    seeded.get("/v1/rooms")  # the connection still serves


def test_hint_and_edge_ids_beyond_the_database_are_422(seeded: TestClient) -> None:
    pts = room_points(np.random.default_rng(2))
    for big in BIG_IDS:
        _refused(seeded, "POST", "/v1/scans", 422, json=body(pts, hint={"room_id": big}))
        _refused(seeded, "POST", "/v1/map/edges", 422, json={"a": 1, "b": big})
    _refused(seeded, "POST", "/v1/scans", 422, json=body(pts, hint={"room_id": 2**31 - 1}))
    assert seeded.get("/v1/map").status_code == 200


def test_far_odometry_and_annotations_are_refused(seeded: TestClient) -> None:
    pts = room_points(np.random.default_rng(3))
    cases = [
        ({"x": 1e308, "y": 0, "theta": 0}, "odometry"),
        ({"x": 0, "y": 101, "theta": 0}, "100 m"),
        ({"x": 0, "y": 0, "theta": 7.0}, "theta"),
    ]
    for odo, hint in cases:
        detail = _refused(seeded, "POST", "/v1/scans", 422, json=body(pts, odometry=odo))
        assert hint in detail, detail
    for x, y in ((1.7e308, 0.0), (0.0, -150.0)):
        ann = {"kind": "door", "x": x, "y": y}
        assert "100 m" in _refused(seeded, "POST", "/v1/rooms/1/annotations", 422, json=ann)


def _ago(**delta: float) -> str:
    return (datetime.now(UTC) - timedelta(**delta)).isoformat()


@pytest.mark.parametrize(
    "taken_at",
    [
        "9999-12-31T23:59:59-23:59",
        "0001-01-01T00:00:00+23:59",
        "2100-01-01T00:00:00Z",
        "1970-01-01T00:00:00Z",
        # ids of their own: xdist's workers must collect the same test names
        pytest.param(_ago(days=-2), id="now-plus-2-days"),
        pytest.param(_ago(days=2), id="now-minus-2-days"),
    ],
)
def test_a_robot_clock_off_by_more_than_the_skew_is_refused(
    seeded: TestClient, taken_at: str
) -> None:
    pts = room_points(np.random.default_rng(4))
    detail = _refused(seeded, "POST", "/v1/scans", 422, json=body(pts, taken_at=taken_at))
    assert "taken_at" in detail and "clock" in detail, detail


def test_a_robot_clock_within_the_skew_is_taken(seeded: TestClient) -> None:
    pts = room_points(np.random.default_rng(5))
    for taken_at in (_ago(hours=23), _ago(hours=-23)):
        r = seeded.post("/v1/scans", json=body(pts, mode="new_room", taken_at=taken_at))
        assert r.status_code == 201, r.text


def test_a_body_that_is_not_utf8_is_422_with_a_detail(seeded: TestClient) -> None:
    raw = b'{"robot_id": "r\xff\xfe", "points": [[1, 2], [3, 4], [5, 6]]}'
    headers = {"content-type": "application/json"}
    detail = _refused(seeded, "POST", "/v1/scans", 422, content=raw, headers=headers)
    assert "UTF-8" in detail
    detail = _refused(
        seeded,
        "POST",
        "/v1/scans/stereo",
        422,
        files=[("meta", ("meta.json", b'{"robot_id": "\xff"}', "application/json"))],
    )
    assert "UTF-8" in detail


def test_a_room_picture_over_the_pixel_limit_is_422_naming_a_scale_that_fits(
    tmp_path: Path,
) -> None:
    corners = [[-90.0, -90.0], [90.0, 90.0], [-90.0, 90.0], [90.0, -90.0], [0.0, 0.0]]
    with make_client(tmp_path) as c:
        room = c.post("/v1/scans", json=body(corners, mode="new_room")).json()["room_id"]
        t0 = time.perf_counter()
        detail = _refused(c, "GET", f"/v1/rooms/{room}/image.png?px_per_m=400", 422)
        assert time.perf_counter() - t0 < 1.0
        assert "px_per_m=22" in detail, detail
        r = c.get(f"/v1/rooms/{room}/image.png?px_per_m=22")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"


# ---- stereo bombs ------------------------------------------------------------------


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    assert ok
    return bytes(buf)


def _stripes(width: int, height: int, period: int = 8) -> np.ndarray:
    img = np.zeros((height, width), dtype=np.uint8)
    img[:, (np.arange(width) % period) < period // 2] = 255
    return img


def _stereo(client: TestClient, views: int, image: bytes) -> tuple[Any, float, int]:
    """Upload ``views`` pairs of ``image``: the answer, seconds and peak traced bytes."""
    meta = {
        "robot_id": "r1",
        "mode": "new_room",
        "camera": CAMERA,
        "views": [
            {"heading_deg": 10.0 * i, "left": f"l{i}", "right": f"r{i}"} for i in range(views)
        ],
    }
    files = [(f"{s}{i}", (f"{s}{i}.png", image, "image/png")) for i in range(views) for s in "lr"]
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        r = client.post("/v1/scans/stereo", data={"meta": json.dumps(meta)}, files=files)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return r, seconds, peak


@pytest.fixture(scope="module")
def stereo_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("bombs")) as c:  # the default limits
        yield c


def test_the_striped_4096_pair_is_refused_fast_from_its_header(stereo_client: TestClient) -> None:
    image = _png(_stripes(4096, 4096))
    assert len(image) < 100_000  # a small upload...
    r, seconds, peak = _stereo(stereo_client, 1, image)  # ...of 2 x 16.8 Mpx
    assert r.status_code == 422 and "ROOMREC_MAX_IMAGE_PIXELS" in r.json()["detail"]
    assert seconds < 1.0 and peak < 200e6, (seconds, peak)


def test_a_36_view_bomb_is_refused_fast_by_the_pixel_budget(stereo_client: TestClient) -> None:
    image = _png(np.zeros((1440, 1440), dtype=np.uint8))  # 2.07 Mpx each: under the image limit
    r, seconds, peak = _stereo(stereo_client, 36, image)
    assert r.status_code == 422 and "ROOMREC_MAX_STEREO_PIXELS" in r.json()["detail"]
    assert seconds < 1.0 and peak < 200e6, (seconds, peak)


def test_a_busy_image_is_refused_before_matching(stereo_client: TestClient) -> None:
    r, seconds, peak = _stereo(stereo_client, 1, _png(_stripes(1280, 960)))
    assert r.status_code == 422 and "too busy" in r.json()["detail"], r.text
    assert seconds < 2.0 and peak < 200e6, (seconds, peak)
